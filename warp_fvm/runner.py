"""Run a scene to completion, writing ``<name>.usd`` and ``series.csv`` frame by frame.

Nothing is lost: each CSV row is flushed as it is made, the USD stage is saved every
``flush_seconds`` and at the end, and both final files are renamed into place. A failure, an
interruption or ``should_stop()`` ends the loop between two frames, with every completed frame
written. With ``checkpoint_every = N`` the state is saved every N frames (and on interruption);
``resume_run(DIR)`` continues from the last checkpoint.
"""

from __future__ import annotations

import logging
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import checkpoint as ckpt
from .advice import scene_warnings
from .errors import SimulationFailure
from .scene import Scene, parse_scene
from .series import SeriesWriter
from .simulation import Frame, Simulation

log = logging.getLogger("warp_fvm")


@dataclass
class RunResult:
    """What a run produced. ``failure`` is set when the simulation broke down (exit 3)."""

    scene: str
    device: str
    steps: int
    frames: list[Frame]
    wall_time: float  # [s], stepping, diagnostics and outputs
    critical_dt: float  # predicted largest stable explicit step [s]
    method: str  # the explicit method critical_dt is for
    out_dir: Path | None
    files: list[Path] = field(default_factory=list)
    failure: SimulationFailure | None = None
    interrupted: bool = False
    steps_run: int = 0  # steps taken by this call (fewer than ``steps`` after a resume)
    frame_count: int = 0  # frames computed by this call (``frames`` may hold fewer)
    at_rest: bool | None = None  # with time.until_static: whether the body came to rest
    solver: str | None = None  # implicit integrators: Newton and Krylov iteration counts

    @property
    def steps_per_second(self) -> float:
        return self.steps_run / self.wall_time if self.wall_time > 0 else float("nan")

    def summary(self) -> str:
        last = self.frames[-1]
        lines = [f"{self.scene}: {self.steps} steps, {self.frame_count} frames on {self.device} "
                 f"in {self.wall_time:.3f} s ({self.steps_per_second:,.0f} steps/s)",
                 f"predicted critical step of {self.method} = {self.critical_dt:.4g} s",
                 f"t = {last.time:.6g} s: kinetic {last.kinetic:.6g} J, elastic {last.elastic:.6g} J,"
                 f" gravity {last.gravity:.6g} J, external work {last.external_work:.6g} J,"
                 f" total {last.total:.6g} J",
                 f"min det F {last.min_det_f:.6g}, probe displacement "
                 f"({last.probe_ux:.6g}, {last.probe_uy:.6g}) m"]
        if self.solver:
            lines.append(self.solver)
        if self.at_rest is not None:
            lines.append("at rest (static tolerance met)" if self.at_rest else
                         "not at rest by the end of time.duration")
        if self.files:
            lines.append("wrote " + ", ".join(str(p) for p in self.files))
        return "\n".join(lines)


class _Outputs:
    """The files of one run folder; ``resume_step`` continues existing ones.

    ``options``: ``vtk`` (bool), ``usd_thickness`` [m] and ``usd_color`` (a field name or None),
    as recorded in run.json.
    """

    def __init__(self, scene: Scene, out_dir: Path | None, usd: bool, flush_seconds: float,
                 resume_step: int | None = None, options: dict | None = None):
        self.series = self.stage = self.vtk = self._fields = None
        self.files: list[Path] = []
        options = options or {}
        self.usd_color = options.get("usd_color")
        self.flush_seconds = flush_seconds
        self._flushed = wallclock.perf_counter()
        if out_dir is None:
            return
        out_dir.mkdir(parents=True, exist_ok=True)
        self.series = SeriesWriter(out_dir / "series.csv", resume_step)
        self.files.append(self.series.path)
        if usd:
            from .usd import UsdWriter

            path = out_dir / f"{scene.name}.usd"
            if resume_step is not None and path.exists():
                self.stage = UsdWriter.reopen(path, resume_step * scene.time.dt)
            else:
                self.stage = UsdWriter(path, scene.name, scene.mesh.triangles,
                                       1.0 / (scene.time.dt * scene.time.output_every),
                                       options.get("usd_thickness") or 0.0, self.usd_color)
            self.files.insert(0, path)
        if options.get("vtk"):
            from .vtk import VtkWriter

            self.vtk = VtkWriter(out_dir, scene.name, scene.mesh.vertices, scene.mesh.triangles,
                                 None if resume_step is None else resume_step * scene.time.dt)
            self.files.append(self.vtk.path)

    def write(self, sim: Simulation, frame: Frame) -> None:
        if self.series is not None:
            self.series.write(frame)
        if self.stage is None and self.vtk is None:
            return
        x, v = sim.positions(), sim.velocities()
        if np.isfinite(x).all() and np.isfinite(v).all():
            fields = None
            if self.vtk is not None or self.usd_color not in (None, "energy"):
                from .fields import TriangleFields

                self._fields = self._fields or TriangleFields(sim.model)
                fields = self._fields.compute(x)
            energy = sim.energy_densities()
            if self.stage is not None:
                self.stage.add_frame(frame.time, x, v, energy,
                                     fields and fields.get(self.usd_color))
            if self.vtk is not None:
                self.vtk.add_frame(frame.time, x, v, energy, fields["cauchy"],
                                   fields["von_mises"], fields["det_f"])
        if wallclock.perf_counter() - self._flushed > self.flush_seconds:
            for writer in (self.stage, self.vtk):
                if writer is not None:
                    writer.save()
            self._flushed = wallclock.perf_counter()

    def close(self) -> None:
        for writer in (self.series, self.stage, self.vtk):
            if writer is not None:
                writer.close()


def _loop(sim: Simulation, outputs: _Outputs, result: RunResult, total: int, write_first: bool,
          checkpoint_every: int | None, out_dir: Path | None, should_stop,
          keep_frames: bool, on_frame=None) -> None:
    every = sim.scene.time.output_every
    frames, first_step = result.frames, sim.step_count
    saving = checkpoint_every is not None and out_dir is not None
    static = sim.scene.time.until_static
    if static:
        result.at_rest = False

    def record() -> None:
        frame = sim.diagnostics()
        if not keep_frames and len(frames) > 1:
            frames.pop()  # keep only the first and the latest frame: memory stays flat
        frames.append(frame)
        result.frame_count += 1
        outputs.write(sim, frame)
        if on_frame is not None:
            on_frame(sim.step_count, total)
        sim.check(frame)
        if static and sim.at_rest(frame, sim.scene.time.static_tolerance):
            result.at_rest = True
        if saving and (frame.step // every) % checkpoint_every == 0:
            ckpt.save_checkpoint(out_dir, sim)

    start = wallclock.perf_counter()
    try:
        if write_first:
            record()
        else:
            frames.append(sim.diagnostics())
            result.frame_count += 1
        while sim.step_count < total and not result.at_rest:
            if should_stop is not None and should_stop():
                raise KeyboardInterrupt
            sim.step(min(every, total - sim.step_count))
            record()
    except SimulationFailure as failure:
        result.failure = failure
    except KeyboardInterrupt:
        result.interrupted = True
        if saving and frames and frames[-1].step == sim.step_count:  # state matches the files
            ckpt.save_checkpoint(out_dir, sim)
    finally:
        result.wall_time = wallclock.perf_counter() - start
        result.steps, result.steps_run = sim.step_count, sim.step_count - first_step
        stats = getattr(sim.integrator, "stats", None)
        if stats is not None and stats.steps:
            result.solver = str(stats)
            log.info("%s: %s", sim.scene.name, stats)
        outputs.close()


def run_scene(scene: Scene, device=None, out_dir: str | Path | None = None, usd: bool = True,
              use_graph: bool | None = None, max_steps: int | None = None,
              checkpoint_every: int | None = None, should_stop=None, on_frame=None,
              flush_seconds: float = 5.0, deterministic: bool = False,
              keep_frames: bool = True, vtk: bool = False, usd_thickness: float = 0.0,
              usd_color: str | None = None, plot: bool = True,
              assembly: str = "atomic") -> RunResult:
    """Simulate ``scene`` for its duration (or ``max_steps``), writing outputs into ``out_dir``.

    Besides series.csv: ``usd`` the stage (``usd_thickness`` [m] > 0 extrudes it to a slab,
    ``usd_color`` a field name of ``fields.FIELDS`` colours it), ``vtk`` the ParaView series,
    ``plot`` energy.png (skipped with a warning without matplotlib).

    ``keep_frames=False`` keeps only the first and the latest frame in ``RunResult.frames`` (the
    files hold them all), so that memory stays flat in long runs.
    The output folder is created only once the model is built. A ``SimulationFailure`` is
    recorded in the result (not raised) after every frame up to it has been written.
    """
    sim = Simulation(scene, device, use_graph=use_graph, deterministic=deterministic,
                     assembly=assembly)
    dt_critical = sim.critical_dt()
    for message in scene_warnings(sim.model, dt_critical):
        log.warning(message)
    out_dir = None if out_dir is None else Path(out_dir)
    total = sim.total_steps if max_steps is None else min(max_steps, sim.total_steps)
    options = {"vtk": vtk, "usd_thickness": usd_thickness, "usd_color": usd_color,
               "plot": plot}
    outputs = _Outputs(scene, out_dir, usd, flush_seconds, options=options)
    if out_dir is not None:  # run.json: how to rebuild this run (resume, render)
        ckpt.write_run_info(out_dir, scene, {"usd": usd, "checkpoint_every": checkpoint_every,
                                             "max_steps": max_steps,
                                             "deterministic": deterministic,
                                             "assembly": assembly, **options})
    result = RunResult(scene.name, str(sim.device), 0, [], 0.0, dt_critical,
                       sim.explicit_method, out_dir, outputs.files)
    _loop(sim, outputs, result, total, True, checkpoint_every, out_dir, should_stop, keep_frames,
          on_frame)
    _plot(result, scene, plot)
    return result


def _plot(result: RunResult, scene: Scene, plot: bool) -> None:
    """energy.png beside series.csv, once the outputs are closed."""
    if plot and result.out_dir is not None:
        from .plots import write_energy_plot

        path = write_energy_plot(result.out_dir, scene)
        if path is not None:
            result.files.append(path)


def resume_run(out_dir: str | Path, device=None, use_graph: bool | None = None,
               should_stop=None, on_frame=None, flush_seconds: float = 5.0,
               keep_frames: bool = True) -> RunResult:
    """Continue the run in ``out_dir`` from its last checkpoint, with the same scene and options."""
    out_dir = Path(out_dir)
    info = ckpt.read_run_info(out_dir)
    scene = parse_scene(info["scene"], info.get("source", str(out_dir / ckpt.RUN_FILE)))
    options = info.get("options", {})
    sim = Simulation(scene, device, use_graph=use_graph,
                     deterministic=options.get("deterministic", False),
                     assembly=options.get("assembly", "atomic"))
    ckpt.load_checkpoint(out_dir, sim)
    outputs = _Outputs(scene, out_dir, options.get("usd", True), flush_seconds, sim.step_count,
                       options)
    max_steps = options.get("max_steps")
    total = sim.total_steps if max_steps is None else min(max_steps, sim.total_steps)
    result = RunResult(scene.name, str(sim.device), 0, [], 0.0, sim.critical_dt(),
                       sim.explicit_method, out_dir, outputs.files)
    _loop(sim, outputs, result, total, False, options.get("checkpoint_every"), out_dir,
          should_stop, keep_frames, on_frame)
    _plot(result, scene, options.get("plot", True))
    return result
