"""Batched scenes (``warp-fvm sweep``): many variants of a scene stepped by one set of launches.

The variants' meshes are stacked: vertices and triangles concatenated, with vertex offsets added
to the triangle indices and traction entries, so one launch of each kernel advances every
variant. The kernels are ``make_kernels(..., batched=True)``: λ and μ per triangle, and the
external work, the diagnostic sums (kinetic, elastic, gravity) and min det F accumulated on the
device per variant (``Elements.variant``, ``Nodes.variant``). On the CPU, where a launch runs its
threads in order, each variant's sums are then added in the same order as in a run of that
variant alone, so its ``series.csv`` equals the single run's bit for bit (tests/test_sweep.py).

Keys shared by the launches must be equal across variants (``SHARED``: the time step and output
cadence, precision, integrator, material model, gravity, damping); material parameters, mesh,
fixed sides, tractions, initial condition and probe may differ. Only ``symplectic_euler`` with
atomic assembly is batched. Failure policy: every variant is written at each frame, then each is
checked; the first failing variant stops the whole batch (exit 3, naming the variant), with every
frame up to the failure written for all variants.
"""

from __future__ import annotations

import csv
import itertools
import logging
import time as wallclock
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import warp as wp

from . import checkpoint as ckpt
from .advice import scene_warnings
from .errors import SceneError, SimulationFailure, format_value
from .kernels import make_kernels
from .model import SCALARS, Model
from .scene import Scene, load_scene
from .schema import parse_toml_value
from .simulation import SERIES_COLUMNS, Frame, Simulation

log = logging.getLogger("warp_fvm")

# Scene attributes that one batch of launches shares: key for messages -> getter.
SHARED = {"time": lambda s: s.time, "precision": lambda s: s.precision,
          "integrator": lambda s: s.integrator, "material.model": lambda s: s.material.model,
          "gravity": lambda s: s.gravity, "damping": lambda s: s.damping}


# -- variants ----------------------------------------------------------------------------------
def _lookup(data, key: str):
    """The value at a dotted key of the scene dict, or None when absent."""
    node = data
    for part in key.split("."):
        if isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        elif isinstance(node, dict) and part in node:
            node = node[part]
        else:
            return None
    return node


def expand_sweep(scene_path, overrides) -> list[tuple[Scene, list[str]]]:
    """Scenes of the cartesian product of the list-valued ``--set`` overrides, each with the
    overrides that make it (``KEY=VALUE`` strings; the ones common to all included).

    A list value sweeps when the key's value in the scene is a scalar, or when its elements are
    lists themselves (``mesh.cells=[[14,4],[28,8]]``); otherwise it is an ordinary override.
    """
    plain, axes = [], []
    for assignment in overrides:
        key, sep, text = assignment.partition("=")
        value = parse_toml_value(text.strip()) if sep else None
        if isinstance(value, list) and value:
            axes.append((key.strip(), value))
        else:
            plain.append(assignment)
    base = load_scene(scene_path, plain)  # validates the file and the common overrides
    sweep_axes = []
    for key, value in axes:
        current = _lookup(base.raw, key)
        nested = all(isinstance(v, list) for v in value)
        if nested or (current is not None and not isinstance(current, (list, dict))):
            sweep_axes.append((key, value))
        else:
            plain.append(f"{key}={format_value(value)}")
    combos = itertools.product(*[[f"{k}={format_value(v)}" for v in vals]
                                 for k, vals in sweep_axes])
    variants = [(load_scene(scene_path, plain + list(c)), plain + list(c)) for c in combos]
    check_variants([s for s, _ in variants])
    return variants


def check_variants(scenes: list[Scene]) -> None:
    """SceneError (one line naming the key) unless the batch-shared keys agree."""
    first = scenes[0]
    if first.integrator.method != "symplectic_euler":
        raise SceneError("sweep batches symplectic_euler only", first.source,
                         "integrator.method", first.integrator.method)
    if first.time.until_static:
        raise SceneError("is not supported by sweep", first.source, "time.until_static", True)
    for i, scene in enumerate(scenes[1:], 1):
        for key, get in SHARED.items():
            a, b = get(first), get(scene)
            if a == b:
                continue
            if hasattr(a, "__dataclass_fields__"):  # name the field that differs
                sub = next(f for f in a.__dataclass_fields__ if getattr(a, f) != getattr(b, f))
                key, a, b = f"{key}.{sub}", getattr(a, sub), getattr(b, sub)
            raise SceneError(f"must be equal across the variants of a sweep (variant 0: "
                             f"{format_value(a)}, variant {i}: {format_value(b)})",
                             scene.source, key)


# -- stacked model -----------------------------------------------------------------------------
class StackedModel(Model):
    """The variants' models concatenated into one, on one device (see the module docstring).

    ``parts``: each variant's own ``Model`` (built on the CPU, for host data and messages);
    ``vertex_offsets``, ``triangle_offsets`` [variants + 1]; ``probes``: global probe vertices.
    """

    def __init__(self, scenes: list[Scene], device=None):
        check_variants(scenes)
        self.scene, self.scenes = scenes[0], scenes
        self.device = wp.get_device(device)
        self.wp_scalar, self.np_scalar = SCALARS[self.scene.precision]
        self.k = make_kernels(self.wp_scalar, self.scene.material.model, False, batched=True)
        self.parts = [Model(s, "cpu") for s in scenes]
        nv = [p.vertex_count for p in self.parts]
        nt = [p.triangle_count for p in self.parts]
        self.vertex_offsets = np.concatenate([[0], np.cumsum(nv)]).astype(int)
        self.triangle_offsets = np.concatenate([[0], np.cumsum(nt)]).astype(int)
        self.variant_count = len(scenes)
        self.vertex_count, self.triangle_count = int(sum(nv)), int(sum(nt))
        self.rest = np.concatenate([p.rest for p in self.parts])
        self.fixed_mask = np.concatenate([p.fixed_mask for p in self.parts])
        self.mass = np.concatenate([p.mass for p in self.parts])
        self.probes = np.array([p.probe + o for p, o in zip(self.parts, self.vertex_offsets)])
        self.lam, self.mu = self.parts[0].lam, self.parts[0].mu
        self.elements, self.nodes, self.loads = self._elements(), self._nodes(), self._loads()

    def _cat(self, get, dtype=None):
        return np.concatenate([get(i, p) for i, p in enumerate(self.parts)]).astype(dtype)

    def _elements(self):
        k, s, off = self.k, self.np_scalar, self.vertex_offsets
        e = k.Elements()
        e.tri = self._array(self._cat(lambda i, p: p.scene.mesh.triangles + off[i], np.int32),
                            wp.vec3i)
        e.dm_inv = self._array(self._cat(lambda i, p: p.geometry.dm_inv, s), k.mat22)
        e.corner = self._array(self._cat(lambda i, p: p.geometry.corner[:, 1:, :], s), k.mat22)
        e.area = self._array(self._cat(lambda i, p: p.geometry.triangle_area, s), self.wp_scalar)
        e.lam, e.mu = self.wp_scalar(self.lam), self.wp_scalar(self.mu)
        full = (lambda attr: lambda i, p: np.full(p.triangle_count, getattr(p, attr)))
        e.lam_e = self._array(self._cat(full("lam"), s), self.wp_scalar)
        e.mu_e = self._array(self._cat(full("mu"), s), self.wp_scalar)
        e.variant = self._array(self._cat(lambda i, p: np.full(p.triangle_count, i), np.int32),
                                wp.int32)
        return e

    def _nodes(self):
        n = super()._nodes()
        n.variant = self._array(self._cat(lambda i, p: np.full(p.vertex_count, i), np.int32),
                                wp.int32)
        return n

    def traction_entries(self):
        """The variants' entries, vertices offset, groups renumbered across variants."""
        entries = [p.traction_entries() for p in self.parts]
        groups = np.cumsum([0] + [len(w) for *_, w in entries])
        vertex = np.concatenate([e[0] + o for e, o in zip(entries, self.vertex_offsets)])
        group = np.concatenate([e[1] + g for e, g in zip(entries, groups)])
        return (vertex.astype(np.int32), group.astype(np.int32),
                np.concatenate([e[2] for e in entries]).reshape(-1, 2),
                np.concatenate([e[3] for e in entries]).reshape(-1, 2))

    def _loads(self):
        loads = super()._loads()
        loads.work = wp.zeros(self.variant_count, dtype=wp.float64, device=self.device)
        return loads

    @property
    def omega_max(self) -> float:
        return max(p.omega_max for p in self.parts)

    def initial_positions(self) -> np.ndarray:
        return np.concatenate([p.initial_positions() for p in self.parts])

    def initial_velocities(self) -> np.ndarray:
        return np.concatenate([p.initial_velocities() for p in self.parts])


class VariantView:
    """One variant of a ``BatchSimulation`` at the last frame, shaped like a ``Simulation`` for
    the writers (``runner._Outputs``) and for ``Simulation.check``."""

    def __init__(self, batch: "BatchSimulation", index: int):
        self.batch, self.index = batch, index
        self.model = batch.model.parts[index]
        self.scene, self.dt = self.model.scene, batch.dt
        self._reference = None
        m = batch.model
        self._v = slice(m.vertex_offsets[index], m.vertex_offsets[index + 1])
        self._t = slice(m.triangle_offsets[index], m.triangle_offsets[index + 1])

    def positions(self):
        return self.batch.frame_x[self._v]

    def velocities(self):
        return self.batch.frame_v[self._v]

    def energy_densities(self):
        return self.batch.frame_psi[self._t]

    @property
    def det_f(self):
        values = self.batch.det_f.numpy()[self._t]
        return SimpleNamespace(numpy=lambda: values)

    def critical_dt(self):
        return self.model.critical_dt()

    def check(self, frame: Frame) -> None:
        Simulation.check(self, frame)


class BatchSimulation(Simulation):
    """A ``Simulation`` of stacked variants; ``diagnostics()`` returns one ``Frame`` per
    variant and ``variants[i]`` views variant i."""

    def __init__(self, scenes: list[Scene], device=None, use_graph: bool | None = None):
        model = StackedModel(scenes, device)
        super().__init__(scenes[0], model.device, use_graph=use_graph, model=model)
        self._sums = wp.zeros(3 * model.variant_count, dtype=wp.float64, device=self.device)
        self._min_det = wp.zeros(model.variant_count, dtype=model.wp_scalar, device=self.device)
        self.variants = [VariantView(self, i) for i in range(model.variant_count)]
        self.frame_x = self.frame_v = self.frame_psi = None

    def diagnostics(self) -> list[Frame]:
        m = self.model
        self._reduce()  # per-variant slots: the batched kernels index sums by variant
        sums = self._sums.numpy().reshape(-1, 3)
        work, min_det = m.loads.work.numpy(), self._min_det.numpy()
        x = self.state.x.numpy()
        self.frame_x, self.frame_v = x.astype(np.float64), self.velocities()
        self.frame_psi = self.energy_densities()
        frames = []
        for i, p in enumerate(m.probes):
            kinetic, elastic, gravity = (float(s) for s in sums[i])
            w = float(work[i])
            u = x[p].astype(np.float64) - m.rest[p]
            frames.append(Frame(self.step_count, self.time, kinetic, elastic, gravity, w,
                                kinetic + elastic + gravity - w, float(min_det[i]),
                                float(u[0]), float(u[1])))
        return frames


# -- runs --------------------------------------------------------------------------------------
@dataclass
class SweepResult:
    name: str
    device: str
    variants: list[list[str]]  # overrides of each variant
    last: list[Frame | None]  # last frame of each variant
    wall_time: float = 0.0
    steps: int = 0
    triangle_steps: int = 0  # Σ over variants of triangles × steps
    failure: tuple[int, SimulationFailure] | None = None
    interrupted: bool = False
    out_dir: Path | None = None
    files: list[Path] = field(default_factory=list)

    def summary(self) -> str:
        rate = self.triangle_steps / self.wall_time if self.wall_time > 0 else float("nan")
        lines = [f"{self.name}: {len(self.variants)} variants, {self.steps} steps on "
                 f"{self.device} in {self.wall_time:.3f} s ({rate:,.0f} triangle-steps/s)"]
        for i, (ov, f) in enumerate(zip(self.variants, self.last)):
            if f is not None:
                lines.append(f"  {i}: {' '.join(ov) or '(base)'}: t = {f.time:.6g} s, total "
                             f"{f.total:.6g} J, probe ({f.probe_ux:.6g}, {f.probe_uy:.6g}) m")
        if self.out_dir is not None:
            last = len(self.variants) - 1
            lines.append(f"wrote {self.out_dir}/{self.name}_0/ … {self.name}_{last}/ and "
                         f"{self.out_dir / 'sweep.csv'}")
        return "\n".join(lines)


def _named(scene: Scene, i: int) -> Scene:
    """Variant i of a sweep is named <name>_<i>: its folder, stage and prim."""
    name = f"{scene.name}_{i}"
    return replace(scene, name=name, raw=dict(scene.raw, name=name))


def _run_info(out_dir: Path, scene: Scene, i: int, overrides, usd: bool) -> None:
    ckpt.write_run_info(out_dir, scene, {"usd": usd, "plot": False,
                                         "sweep": {"index": i, "overrides": overrides}})


def run_sweep(variants: list[tuple[Scene, list[str]]], device=None, out_dir=None,
              usd: bool = True, use_graph: bool | None = None, one_by_one: bool = False,
              should_stop=None, flush_seconds: float = 5.0) -> SweepResult:
    """Run the variants batched (or ``one_by_one`` with ``run_scene``), one folder each under
    ``out_dir`` plus ``sweep.csv``. Failures are recorded in the result, not raised."""
    from .runner import _Outputs, run_scene

    name = variants[0][0].name
    variants = [(_named(s, i), o) for i, (s, o) in enumerate(variants)]
    scenes = [s for s, _ in variants]
    out_dir = None if out_dir is None else Path(out_dir)
    result = SweepResult(name, str(wp.get_device(device)), [o for _, o in variants],
                         [None] * len(scenes), out_dir=out_dir)
    start = wallclock.perf_counter()
    if one_by_one:
        for i, (scene, overrides) in enumerate(variants):
            folder = None if out_dir is None else out_dir / scene.name
            r = run_scene(scene, device, folder, usd=usd, use_graph=use_graph, plot=False,
                          keep_frames=False, should_stop=should_stop, flush_seconds=flush_seconds)
            if folder is not None:
                _run_info(folder, scene, i, overrides, usd)
            result.last[i], result.steps = r.frames[-1], r.steps
            result.triangle_steps += r.steps_run * scene.mesh.triangle_count
            if r.failure is not None or r.interrupted:
                result.failure = (i, r.failure) if r.failure is not None else None
                result.interrupted = r.interrupted
                break
    else:
        _run_batched(BatchSimulation(scenes, device, use_graph), variants, result, usd,
                     flush_seconds, should_stop, _Outputs)
    result.wall_time = wallclock.perf_counter() - start
    if out_dir is not None:
        _write_table(out_dir / "sweep.csv", result)
        result.files.append(out_dir / "sweep.csv")
    return result


def _run_batched(sim: BatchSimulation, variants, result: SweepResult, usd: bool,
                 flush_seconds: float, should_stop, outputs_cls) -> None:
    messages = dict.fromkeys(m for p in sim.model.parts for m in scene_warnings(p, p.critical_dt()))
    for message in messages:
        log.warning(message)
    outputs = []
    for i, (scene, overrides) in enumerate(variants):
        folder = None if result.out_dir is None else result.out_dir / scene.name
        outputs.append(outputs_cls(scene, folder, usd, flush_seconds))
        if folder is not None:
            _run_info(folder, scene, i, overrides, usd)
    total, every = sim.total_steps, sim.scene.time.output_every
    first = sim.step_count

    def record() -> None:
        frames = sim.diagnostics()
        for view, out, frame in zip(sim.variants, outputs, frames):
            out.write(view, frame)
        result.last = frames
        for i, (view, frame) in enumerate(zip(sim.variants, frames)):
            try:
                view.check(frame)
            except SimulationFailure as failure:
                result.failure = (i, failure)
                raise

    try:
        record()
        while sim.step_count < total:
            if should_stop is not None and should_stop():
                raise KeyboardInterrupt
            sim.step(min(every, total - sim.step_count))
            record()
    except SimulationFailure:
        pass
    except KeyboardInterrupt:
        result.interrupted = True
    finally:
        result.steps = sim.step_count
        result.triangle_steps = (sim.step_count - first) * sim.model.triangle_count
        for out in outputs:
            out.close()


def _write_table(path: Path, result: SweepResult) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["variant", "overrides", *SERIES_COLUMNS, "failed"])
        failed = None if result.failure is None else result.failure[0]
        for i, (ov, frame) in enumerate(zip(result.variants, result.last)):
            row = frame.row() if frame is not None else [""] * len(SERIES_COLUMNS)
            w.writerow([i, " ".join(ov), *(repr(v) if isinstance(v, float) else v for v in row),
                        int(failed == i)])
