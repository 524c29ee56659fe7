"""Run a 3D scene (``io/scene3d.Scene3D``) into a run folder: ``series.csv``, ``<name>.usd``,
``energy.png`` (as in 2D, ``io/plots.py``) and, with ``vtk``, the ParaView series
``vtk/frame_NNNN.vtu`` + ``<name>.pvd``.

The smallest honest path through the 2D machinery: the ``TetModel`` (``core/model3d.py``) is
stepped by the explicit solvers of ``solvers/explicit.py``, the steps between two frames
replayed from captured graphs by the 2D mechanism (``sim/simulation.GraphStepping`` through its
``Stepper``: graphs of at most ``CAPTURE_CHUNK`` steps, Warp's CPU graphs on the CPU; the
first frame of each length captures, which the step time includes); at each output
frame (every ``output_every`` steps, and the last step) the energies and the probe
displacements go to ``series.csv`` (``io/series.SeriesWriter``: the 2D columns with probe_uz
after them; ``elastic`` is Σ V_e Ψ_e [J]), the boundary surface to the USD stage
(``io/usd.UsdWriter``: a time-sampled ``UsdGeom.Mesh`` of the boundary faces, outward wound,
``elasticEnergyDensity`` there being Ψ [J/m³] of the tet under each face), the whole tet mesh
to the ParaView series (``io/vtk.VtkWriter``: displacement and velocity per vertex; Ψ [J/m³], the
Cauchy stress σ = P Fᵀ / det F, von Mises and det F per tet; its index rewritten every
``flush_seconds`` and at the end), and the frame is
checked by the 2D failure detector (non-finite state, spurious energy growth; inverted tets are
judged here the same way as triangles there). Exit codes as in 2D: bad input 2, a failure 3,
a write error 4, interrupted 130.

Not supported in 3D yet: checkpoints and ``resume``, sweeps,
USD slabs, the implicit, gather and resident solvers, ``until_static``, probes
other than nearest vertices, the round-off floor of the energy check.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import warp as wp

from .. import interrupts
from ..core.builder import ModelBuilder
from ..core.diagnostics import Frame
from ..core.fields import FIELDS, von_mises
from ..core.probes import nearest_vertex
from ..core.tetmesh import boundary_faces_and_owners
from ..errors import OutputError, SceneError, SimulationFailure
from ..io import layout
from ..io.scene_build import no_free_vertex
from ..solvers import SOLVERS
from .checks import FailureDetector
from .simulation import Stepper



def build(scene, device):
    """(model, solver, dt [s]) of a ``Scene3D``; dt = safety × the critical step for "auto"."""
    b = ModelBuilder(scene.mesh, scene.material, precision=scene.precision,
                     gravity=scene.gravity, damping=scene.damping)
    for side in scene.fixed:
        b.fix(side)
    for tr in scene.tractions:
        b.add_traction(tr.side, tr.value, start=tr.start, stop=tr.stop)
    X = scene.mesh.vertices
    origin = np.asarray(scene.origin)
    b.set_initial(positions=origin + np.asarray(scene.stretch) * (X - origin),
                  velocities=np.asarray(scene.velocity))
    model = b.finalize(device)
    solver = SOLVERS[scene.method](model)
    dt = scene.time.dt
    if dt is None:
        if model.fixed_mask.all():
            raise no_free_vertex(scene.source)
        dt = scene.safety * model.critical_dt(scene.method)
    return model, solver, dt


class _Detector(FailureDetector):
    """The 2D detector with the inversion checks worded for tets."""

    def _inversion(self, frame, sim, variant: int) -> None:
        if frame.min_det_f > 0.0:
            return
        det = sim.det_f(variant)
        e = int(np.argmin(det))
        if not self.survives_inversion:
            raise SimulationFailure(f"tet {e} {sim.model.tets[e].tolist()} inverted: det F = "
                                    f"{det[e]:.4g} <= 0", frame.step, frame.time)
        self.warned_inversion = True

    def finish(self, frame, sim, variant: int = 0) -> None:
        if frame.min_det_f <= 0.0:
            det = sim.det_f(variant)
            raise SimulationFailure(f"{int((det <= 0).sum())} tet(s) still inverted at the end "
                                    f"of the run (min det F = {det.min():.4g})", frame.step,
                                    frame.time)


@dataclass
class Result3D:
    """What a 3D run did: steps taken of total_steps, the last frame, failure / interrupted /
    output_error, the files written."""

    name: str
    steps: int
    total_steps: int
    dt: float
    tets: int
    frame: Frame | None = None
    failure: SimulationFailure | None = None
    interrupted: bool = False
    output_error: OutputError | None = None
    files: tuple[str, ...] = ()
    step_seconds: float = 0.0  # wall time spent stepping [s]

    def summary(self) -> str:
        f = self.frame
        tail = "" if f is None else (
            f", t = {f.time:.4g} s: kinetic {f.kinetic:.4g} J, elastic {f.elastic:.4g} J, "
            f"probe u = ({f.probe_ux:.4g}, {f.probe_uy:.4g}, {f.probes[0]:.4g}) m, min det F "
            f"{f.min_det_f:.4g}")
        rate = f", {self.steps / self.step_seconds:,.0f} steps/s" if self.step_seconds > 0 else ""
        return (f"{self.name}: {self.steps} of {self.total_steps} steps of dt = {self.dt:.4g} s "
                f"on {self.tets} tets (3D{rate}){tail}; wrote "
                f"{', '.join(self.files) or 'nothing'}")


class _Run(Stepper):
    """The stepper and the pieces the failure detector asks about (``sim/checks.py``)."""

    def __init__(self, name, model, solver, dt):
        super().__init__(model, solver, dt)
        self.name = name

    def critical_dt(self) -> float:
        return self.model.critical_dt(self.solver.name)

    def positions(self, variant: int = 0) -> np.ndarray:
        return self.state.x.numpy()

    def velocities(self, variant: int = 0) -> np.ndarray:
        return self.state.v.numpy()

    def det_f(self, variant: int = 0) -> np.ndarray:
        return self.model.element_fields(self.state.x)[1]


# What of ``OutputOptions`` (sim/runner.py) a 3D run honours; the others are 2D-only.
TWO_D_ONLY_OUTPUTS = {"usd_thickness": 0.0, "usd_chunk_frames": None}


def check_outputs(outputs) -> None:
    """ValueError for an ``OutputOptions`` a 3D run cannot honour (before any file is touched)."""
    from ..io.vtk import COMPRESSION

    for name, default in TWO_D_ONLY_OUTPUTS.items():
        if getattr(outputs, name) != default:
            raise ValueError(f"OutputOptions.{name} is 2D-only; a tet scene runs without it")
    if outputs.usd_color not in (None, *FIELDS):
        raise ValueError(f"usd_color must be None or one of {tuple(FIELDS)}, not "
                         f"{outputs.usd_color!r}")
    if outputs.vtk_compress not in COMPRESSION:
        raise ValueError(f"vtk_compress must be one of {COMPRESSION}, not "
                         f"{outputs.vtk_compress!r}")


def run_scene3d(scene, device, out_dir, *, outputs=None, overwrite: bool = False,
                on_frame=None, should_stop=None) -> Result3D:
    """Run ``scene`` into ``out_dir`` (module docstring) with ``outputs`` (an ``OutputOptions``:
    usd, vtk, vtk_compress, plot, flush_seconds; default: the USD stage and energy.png);
    ``on_frame(step, total, time)`` after each frame; ``should_stop()`` ends the run between
    frames."""
    from .runner import OutputOptions

    outputs = OutputOptions() if outputs is None else outputs
    check_outputs(outputs)
    out = Path(out_dir)
    model, solver, dt = build(scene, device)
    if not (math.isfinite(dt) and dt > 0):
        raise SceneError("the predicted critical step is not a positive number", scene.source,
                         "time.dt", "auto")
    total = scene.time.steps if scene.time.dt is not None else max(
        1, int(round(scene.time.duration / dt)))
    every = scene.time.output_every
    if scene.time.dt is None and scene.time.usd_fps is not None:
        from ..io.scene import stride_for_fps

        every = stride_for_fps(dt, scene.time.usd_fps)
    result = Result3D(scene.name, 0, total, dt, model.tet_count)
    out.mkdir(parents=True, exist_ok=True)
    with layout.RunLock(out):
        held = layout.holds_run(out, [scene.name])
        if held and not overwrite:
            raise SceneError(f"holds another run's files ({held[0].name}, ...): use --overwrite "
                             f"to replace them", str(out))
        layout.remove_run(out, [scene.name])
        _loop(scene, _Run(scene.name, model, solver, dt), (total, every), out, outputs, result,
              on_frame, should_stop)
    return result


def _loop(scene, run, steps, out, outputs, result, on_frame, should_stop):
    """Step ``run`` to ``steps`` = (total, every), recording each frame (a signal is held until
    the frame is whole, as in ``sim/loop.py``), then close the writers and draw energy.png."""
    from ..io.series import SeriesWriter
    from ..io.vtk import VtkWriter

    model, dt, (total, every) = run.model, run.dt, steps
    points = [scene.probe] + [point for _, point in scene.more_probes]
    probes = [nearest_vertex(scene.mesh, p) for p in points]
    faces, owner = boundary_faces_and_owners(model.tets)
    surface, local = np.unique(faces, return_inverse=True)
    local = local.reshape(faces.shape)
    detector = _Detector(scene.energy_growth, model.law.survives_inversion)
    series = SeriesWriter(out / "series.csv", extra=("probe_uz",) + tuple(
        f"probe_{name}_u{c}" for name, _ in scene.more_probes for c in "xyz"))
    writer = vtk = None

    def record(step: int, frame_index: int) -> Frame:
        s0 = run.state
        x, psi_det = s0.x.numpy(), model.element_fields(s0.x)  # one launch for all below
        frame = _frame(model, s0, x, step, dt, probes, psi_det)
        result.frame, result.steps = frame, step
        series.write(frame)
        if writer is None and vtk is None:
            return frame
        v = s0.v.numpy()
        fields = dict(zip(("energy", "det_f"), psi_det))
        if vtk is not None or outputs.usd_color == "von_mises":
            fields["stress"] = model.element_stress(s0.x)
            fields["von_mises"] = von_mises(fields["stress"])
        if writer is not None:
            color = fields[outputs.usd_color][owner] if outputs.usd_color else None
            writer.add_frame(frame_index, frame.time, step, x[surface], v[surface],
                             fields["energy"][owner], color)
        if vtk is not None:
            vtk.add_frame(frame.time, x, v, fields["energy"], fields["stress"],
                          fields["von_mises"], fields["det_f"], owned=True)
            if time.perf_counter() - flushed[0] > outputs.flush_seconds:
                vtk.save()
                flushed[0] = time.perf_counter()
        return frame

    flushed = [time.perf_counter()]
    try:
        with interrupts.running():
            if outputs.usd:
                from ..io.usd import UsdWriter

                writer = UsdWriter(out / f"{scene.name}.usd", scene.name, local,
                                   1.0 / (dt * every), color_field=outputs.usd_color)
            if outputs.vtk:
                vtk = VtkWriter(out, scene.name, model.rest, model.tets,
                                compress=outputs.vtk_compress)
            step, frame_index = 0, 0
            while True:
                with interrupts.critical():
                    frame = record(step, frame_index)
                try:
                    detector.check(frame, run)
                    if step >= total:
                        detector.finish(frame, run)
                except SimulationFailure as exc:
                    result.failure = exc
                    break
                if on_frame is not None:
                    on_frame(step, total, frame.time)
                if step >= total:
                    break
                if should_stop is not None and should_stop():
                    raise KeyboardInterrupt
                n = min(every, total - step)
                t0 = time.perf_counter()
                run.step(n)
                wp.synchronize_device(model.device)
                result.step_seconds += time.perf_counter() - t0
                step += n
                frame_index += 1
    except KeyboardInterrupt:
        result.interrupted = True
    except OutputError as exc:
        result.output_error = exc
    finally:
        interrupts.closing()
        for close in [w.close for w in (writer, vtk) if w is not None] + [series.close]:
            try:
                close()
            except OutputError as exc:
                result.output_error = result.output_error or exc
    result.files = ("series.csv",) + ((f"{scene.name}.usd",) if writer is not None else ()) + (
        (vtk.path.name, "vtk/") if vtk is not None else ())
    if outputs.plot and result.output_error is None:
        from ..io.plots import write_energy_plot

        try:
            if write_energy_plot(out, scene) is not None:
                result.files += ("energy.png",)
        except OutputError as exc:
            result.output_error = exc


def _frame(model, state, x: np.ndarray, step: int, dt: float, probes: list[int],
           fields) -> Frame:
    """The diagnostics of a state (positions ``x`` [n, 3] m, its host copy; ``fields``: its
    ``element_fields``) as a 2D ``Frame``: the first probe vertex's u_x, u_y, then in ``probes``
    its u_z and u_x, u_y, u_z of each other probe vertex [m]."""
    e = model.energies(state, fields=fields)
    u = (x[probes] - model.rest[probes]).astype(float)
    return Frame(step, step * dt, e["kinetic"], e["elastic"], e["gravity"], e["work"],
                 e["total"], e["min_det_f"], float(u[0, 0]), float(u[0, 1]),
                 tuple(u.ravel()[2:].tolist()))
