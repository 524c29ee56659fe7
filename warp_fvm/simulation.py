"""``Simulation``: a model, its state, the integrator, graph replay and per-frame diagnostics.

Diagnostics at a frame (all [J] unless noted), with x0 the positions at t = 0:

    kinetic        K = ½ Σ_i M_i |v_i|²
    elastic        U = Σ_e Ψ(E^e) A_e
    gravity        G = −Σ_i M_i g · (x_i − x0_i)           (potential relative to the start)
    external_work  W = Σ_steps Δt Σ_i f_ext,i · v_i^{n+1}  (work of the tractions so far)
    total          K + U + G − W                            (conserved by the exact dynamics)
    min_det_f      min_e det F^e [-]
    probe_ux/uy    x_p − X_p of the probe vertex [m]
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import warp as wp

from .errors import SimulationFailure
from .integrator import make_integrator
from .model import Model
from .scene import Scene

SERIES_COLUMNS = ("step", "time", "kinetic", "elastic", "gravity", "external_work", "total",
                  "min_det_f", "probe_ux", "probe_uy")


@dataclass(frozen=True)
class Frame:
    """Diagnostics of one output frame (see the module docstring)."""

    step: int
    time: float
    kinetic: float
    elastic: float
    gravity: float
    external_work: float
    total: float
    min_det_f: float
    probe_ux: float
    probe_uy: float

    def row(self) -> tuple:
        return tuple(asdict(self)[c] for c in SERIES_COLUMNS)


class Simulation:
    """Run a scene on a device.

    deterministic: compile the kernels in Warp's run-to-run deterministic mode (for CUDA).
    model: an already built model (``batch.StackedModel`` for sweeps); default: ``Model(scene)``.
    use_graph: capture the steps of one output frame in a graph and replay it (default: on).
        Warp captures graphs on CUDA and on the CPU; on the CPU replay removes the Python launch
        overhead (about 17x faster per step on the 14 x 4 seed mesh, benchmarks/step_rate.py).
    """

    def __init__(self, scene: Scene, device=None, use_graph: bool | None = None,
                 deterministic: bool = False, assembly: str = "atomic", model: Model | None = None):
        self.scene = scene
        self.model = Model(scene, device, deterministic) if model is None else model
        self.device = self.model.device
        self.assembly = assembly
        self.integrator = make_integrator(scene.integrator, assembly)
        self.state = self.model.state()
        self.x0 = wp.clone(self.state.x)
        self.dt = scene.time.dt
        self.step_count = 0
        self.integrator.prime(self.model, self.state)
        explicit = self.integrator.explicit
        self.use_graph = explicit if use_graph is None else (use_graph and explicit)
        self._reference = None  # (total at the first frame, max kinetic + elastic so far)
        self._graphs: dict[tuple[int, int], tuple] = {}  # (steps, start buffer) -> (graph, end buffer)
        m, dev, scalar = self.model, self.device, self.model.wp_scalar
        self._sums = wp.zeros(3, dtype=wp.float64, device=dev)
        self._min_det = wp.zeros(1, dtype=scalar, device=dev)
        self.energy_density = wp.zeros(m.triangle_count, dtype=scalar, device=dev)
        self.det_f = wp.zeros(m.triangle_count, dtype=scalar, device=dev)

    @property
    def time(self) -> float:
        return self.step_count * self.dt

    @property
    def total_steps(self) -> int:
        return self.scene.time.steps

    def restart(self) -> None:
        """Rebuild the integrator's memory after the state was replaced (checkpoint restore)."""
        self._graphs.clear()
        self.integrator = make_integrator(self.scene.integrator, self.assembly)
        self.integrator.prime(self.model, self.state)

    # -- stepping ------------------------------------------------------------------------------
    def _launch_steps(self, n: int) -> None:
        for _ in range(n):
            self.integrator.step(self.model, self.state, self.state, self.dt)

    def step(self, n: int = 1) -> None:
        """Advance n steps (replaying a captured graph of n steps when graphs are on)."""
        if n <= 0:
            return
        if self.use_graph:
            # Double-buffered integrators (gather) start from one of two buffers: a graph is
            # recorded per start buffer, and replaying it leaves the other one current if n is odd.
            parity = getattr(self.integrator, "parity", 0)
            entry = self._graphs.get((n, parity))
            if entry is None:
                with wp.ScopedCapture(device=self.device) as capture:
                    self._launch_steps(n)
                entry = self._graphs[(n, parity)] = (capture.graph,
                                                     getattr(self.integrator, "parity", 0))
            elif hasattr(self.integrator, "set_parity"):
                self.integrator.set_parity(entry[1])
            wp.capture_launch(entry[0])
        else:
            self._launch_steps(n)
        self.step_count += n

    # -- reading state -------------------------------------------------------------------------
    @property
    def explicit_method(self) -> str:
        """The scene's integrator if explicit, else symplectic Euler (the limit quoted)."""
        return self.scene.integrator.method if self.integrator.explicit else "symplectic_euler"

    def critical_dt(self) -> float:
        """Predicted largest stable step [s] of ``explicit_method``."""
        return self.model.critical_dt(self.explicit_method)

    def positions(self) -> np.ndarray:
        """Positions x [m], float64, shape [vertex_count, 2]."""
        return self.state.x.numpy().astype(np.float64)

    def velocities(self) -> np.ndarray:
        """Velocities v [m/s], float64, shape [vertex_count, 2]."""
        return self.state.v.numpy().astype(np.float64)

    def energy_densities(self) -> np.ndarray:
        """Ψ per triangle at the last ``diagnostics()`` [J/m²], shape [triangle_count]."""
        return self.energy_density.numpy().astype(np.float64)

    def _reduce(self) -> None:
        """Per-frame reductions on the device: Ψ and det F per triangle into energy_density and
        det_f; kinetic, elastic and gravity sums into _sums; min det F into _min_det."""
        m, k, dev = self.model, self.model.k, self.device
        self._sums.zero_()
        self._min_det.fill_(np.inf)
        wp.launch(k.element_diagnostics, m.triangle_count,
                  inputs=[m.elements, self.state.x, self.energy_density, self.det_f, self._sums,
                          self._min_det], device=dev)
        wp.launch(k.node_diagnostics, m.vertex_count,
                  inputs=[m.nodes, self.state.x, self.state.v, self.x0, self._sums], device=dev)

    def diagnostics(self) -> Frame:
        m = self.model
        self._reduce()
        kinetic, elastic, gravity = (float(s) for s in self._sums.numpy())
        work = float(m.loads.work.numpy()[0])
        probe = self.state.x[m.probe: m.probe + 1].numpy()[0].astype(np.float64)
        u = probe - m.rest[m.probe]
        return Frame(self.step_count, self.time, kinetic, elastic, gravity, work,
                     kinetic + elastic + gravity - work, float(self._min_det.numpy()[0]),
                     float(u[0]), float(u[1]))

    def elastic_forces(self) -> np.ndarray:
        """Nodal elastic forces Σ_e P^e g_i^e of the current positions [N], float64 [n, 2]."""
        m = self.model
        f = wp.zeros(m.vertex_count, dtype=m.k.vec2, device=self.device)
        wp.launch(m.k.elastic_forces, m.triangle_count, inputs=[m.elements, self.state.x, f],
                  device=self.device)
        return f.numpy().astype(np.float64)

    def residual(self) -> float:
        """Out-of-balance force over the free vertices, ‖f_elastic + f_applied‖ / ‖f_applied‖
        (relative to the elastic force when nothing is applied)."""
        out_of_balance, scale = self._residual_norms()
        return out_of_balance / scale

    def _residual_norms(self) -> tuple[float, float]:
        free = ~self.model.fixed_mask
        elastic = self.elastic_forces()[free]
        load = self.model.external_load(self.time)[free]
        scale = np.linalg.norm(load) or np.linalg.norm(elastic) or 1.0
        return float(np.linalg.norm(elastic + load)), float(scale)

    def residual_floor(self) -> float:
        """Round-off level of ‖f_elastic‖ [N]: positions are stored absolutely, so each force
        carries an error of about ε (λ + 2μ) |x|; summed over the free vertices."""
        m = self.model
        eps = float(np.finfo(m.np_scalar).eps)
        extent = float(np.abs(self.positions()).max())
        return 100.0 * eps * (m.lam + 2.0 * m.mu) * extent * np.sqrt(np.count_nonzero(
            ~m.fixed_mask))

    def at_rest(self, frame: Frame, tolerance: float) -> bool:
        """Static: kinetic/elastic energy below ``tolerance`` and the out-of-balance force below
        ``tolerance`` × the applied load, or below the round-off floor (``residual_floor``)."""
        if frame.kinetic > tolerance * max(frame.elastic, np.finfo(float).tiny):
            return False
        out_of_balance, scale = self._residual_norms()
        return out_of_balance <= max(tolerance * scale, self.residual_floor())

    def check(self, frame: Frame) -> None:
        """Raise ``SimulationFailure`` for a non-finite state, an inverted triangle (det F ≤ 0,
        except for ``neo_hookean``, which is built to recover) or energy growth: total − total at
        the first checked frame > ``integrator.energy_growth`` × the largest kinetic + elastic
        energy so far (an unstable explicit step feeds spurious energy into the motion)."""
        values = np.array(frame.row(), dtype=np.float64)
        if not np.isfinite(values).all():
            x, v = self.positions(), self.velocities()
            bad = np.flatnonzero(~(np.isfinite(x).all(axis=1) & np.isfinite(v).all(axis=1)))
            where = f"vertex {bad[0]} has x = {x[bad[0]].tolist()}, v = {v[bad[0]].tolist()}" \
                if bad.size else "energies are not finite"
            raise SimulationFailure(f"non-finite state: {where}", frame.step, frame.time)
        mechanical = frame.kinetic + frame.elastic
        if self._reference is None:
            self._reference = [frame.total, mechanical]
        self._reference[1] = max(self._reference[1], mechanical)
        growth = frame.total - self._reference[0]
        bound = self.scene.integrator.energy_growth * self._reference[1]
        if self._reference[1] > 0 and growth > bound:
            raise SimulationFailure(
                f"energy growth: total energy rose by {growth:.4g} J, more than "
                f"{self.scene.integrator.energy_growth:g} x the largest kinetic + elastic energy "
                f"{self._reference[1]:.4g} J (unstable time step? predicted critical step "
                f"{self.critical_dt():.4g} s, dt = {self.dt:.4g} s)",
                frame.step, frame.time)
        if frame.min_det_f <= 0.0 and self.scene.material.model != "neo_hookean":
            det = self.det_f.numpy()
            e = int(np.argmin(det))
            tri = self.model.scene.mesh.triangles[e].tolist()
            raise SimulationFailure(f"triangle {e} {tri} inverted: det F = {det[e]:.4g} <= 0",
                                    frame.step, frame.time)
