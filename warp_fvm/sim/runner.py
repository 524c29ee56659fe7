"""Run a scene to completion into a run folder: ``<name>.usd``, ``series.csv``, ``energy.png``.

Nothing is lost: each CSV row is flushed as it is made, the USD stage's open chunk (its value
clips, ``io/usd_clips.py``) and the VTU index are saved every ``flush_seconds`` and at the end,
and the final files are renamed into place. A failure, an interruption or ``should_stop()``
ends the loop between two frames, with every completed frame written. With
``checkpoint_every = N`` the state is saved every N frames (and on interruption);
``resume_run(DIR)`` continues from the last checkpoint.

Options come in three groups: ``OutputOptions`` (what is written), ``ExecutionOptions`` (how the
device runs it) and ``RunControl`` (how long, checkpoints, stop and progress callbacks).
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

from ..errors import SimulationFailure
from ..io import checkpoint as ckpt
from ..io.scene import Scene, parse_scene
from ..io.series import probe_columns
from .advice import scene_warnings
from .loop import run_loop
from .recorders import (CallbackRecorder, CheckpointRecorder, EnergyPlotRecorder,
                        SeriesRecorder, UsdRecorder, VtkRecorder, frame_index)
from .simulation import Simulation

log = logging.getLogger("warp_fvm")


@dataclass(frozen=True)
class OutputOptions:
    """usd: the stage (``usd_thickness`` [m] > 0 extrudes it to a slab, ``usd_color`` a field
    of ``core.fields.FIELDS`` colours it, ``usd_chunk_frames`` frames per chunk file, default
    about 4 MB); vtk: the ParaView series (``vtk_compress``: ``none``, raw binary, or
    ``zlib``); plot: energy.png (skipped with a warning without
    matplotlib); flush_seconds: how often the open files are saved."""

    usd: bool = True
    vtk: bool = False
    usd_thickness: float = 0.0
    usd_color: str | None = None
    plot: bool = True
    flush_seconds: float = 5.0
    usd_chunk_frames: int | None = None
    vtk_compress: str = "none"


@dataclass(frozen=True)
class ExecutionOptions:
    """use_graph: replay captured graphs (default: for explicit solvers); deterministic: Warp's
    RUN_TO_RUN atomics (CUDA); assembly: ``atomic`` or ``gather``; stepping: ``auto``,
    ``resident`` (one launch per output frame) or ``launches`` (``solvers.resident``)."""

    use_graph: bool | None = None
    deterministic: bool = False
    assembly: str = "atomic"
    stepping: str = "auto"


@dataclass(frozen=True)
class RunControl:
    """max_steps: stop earlier than the scene's duration; checkpoint_every: save the state every
    N output frames; should_stop(): polled between frames; on_frame(step, total), or
    on_frame(step, total, time) with the simulated time [s]: called at each frame;
    keep_frames=False keeps only the first and latest frame in ``RunResult.frames`` (the files
    hold them all), so that memory stays flat in long runs."""

    max_steps: int | None = None
    checkpoint_every: int | None = None
    should_stop: Callable[[], bool] | None = None
    on_frame: Callable[[int, int], None] | None = None
    keep_frames: bool = True


@dataclass
class RunResult:
    """What a run produced. ``failure`` is set when the simulation broke down (exit 3)."""

    scene: str
    device: str
    steps: int
    frames: list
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


def scene_recorders(scene: Scene, out_dir: Path, outputs: OutputOptions, *,
                    variant: int = 0, resume_step: int | None = None) -> list:
    """The file recorders of one scene's run folder: series.csv, the USD stage, the VTU series
    (``resume_step``: continue the existing files up to that step)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    every = scene.time.output_every
    resume_time = None if resume_step is None else resume_step * scene.time.dt
    extra = probe_columns(prefix for prefix, _ in scene.probe_points[1:])
    recorders = [SeriesRecorder(out_dir / "series.csv", variant, resume_step, extra)]
    if outputs.usd:
        recorders.insert(0, UsdRecorder(out_dir / f"{scene.name}.usd", scene.name,
                                        scene.mesh.triangles, scene.time.frames_per_second,
                                        every, thickness=outputs.usd_thickness or 0.0,
                                        color=outputs.usd_color, variant=variant,
                                        chunk_frames=outputs.usd_chunk_frames,
                                        resume_frame=(None if resume_step is None else
                                                      frame_index(resume_step, every))))
    if outputs.vtk:
        recorders.append(VtkRecorder(out_dir, scene.name, scene.mesh.vertices,
                                     scene.mesh.triangles, variant=variant,
                                     resume_time=resume_time, compress=outputs.vtk_compress))
    return recorders


def _run(sim: Simulation, out_dir: Path | None, outputs: OutputOptions, control: RunControl,
         *, resume_step: int | None = None) -> RunResult:
    scene = sim.scene
    total = sim.total_steps if control.max_steps is None else min(control.max_steps,
                                                                  sim.total_steps)
    recorders = [] if out_dir is None else scene_recorders(scene, out_dir, outputs,
                                                           resume_step=resume_step)
    files = [p for r in recorders for p in r.files]
    if out_dir is not None and control.checkpoint_every is not None:
        recorders.append(CheckpointRecorder(out_dir, control.checkpoint_every,
                                            scene.time.output_every))
    if control.on_frame is not None:
        recorders.append(CallbackRecorder(control.on_frame, total))
    plot = EnergyPlotRecorder(out_dir, scene) if out_dir is not None and outputs.plot else None
    if plot is not None:
        recorders.append(plot)
    outcome = run_loop(sim, recorders, total=total, write_first=resume_step is None,
                       should_stop=control.should_stop, keep_frames=control.keep_frames,
                       static_tolerance=(scene.time.static_tolerance if scene.time.until_static
                                         else None), flush_seconds=outputs.flush_seconds)
    stats = sim.solver.stats
    return RunResult(scene.name, str(sim.device), sim.step_count, outcome.frames,
                     outcome.wall_time, sim.critical_dt(), sim.explicit_method, out_dir,
                     files + (plot.files if plot is not None else []),
                     None if outcome.failure is None else outcome.failure[1],
                     outcome.interrupted, outcome.steps_run, outcome.frame_count,
                     outcome.at_rest, str(stats) if stats is not None and stats.steps else None)


def run_scene(scene: Scene, device=None, out_dir: str | Path | None = None, *,
              outputs: OutputOptions = OutputOptions(),
              execution: ExecutionOptions = ExecutionOptions(),
              control: RunControl = RunControl()) -> RunResult:
    """Simulate ``scene`` for its duration (or ``control.max_steps``), writing ``outputs`` into
    ``out_dir`` (none when it is None).

    The output folder is created only once the model is built. A ``SimulationFailure`` is
    recorded in the result (not raised) after every frame up to it has been written.
    """
    sim = Simulation(scene, device, use_graph=execution.use_graph,
                     deterministic=execution.deterministic, assembly=execution.assembly,
                     stepping=execution.stepping)
    for message in scene_warnings(sim.scene, sim.critical_dt()):
        log.warning(message)
    out_dir = None if out_dir is None else Path(out_dir)
    if out_dir is not None:  # run.json: how to rebuild this run (resume, render)
        out_dir.mkdir(parents=True, exist_ok=True)
        ckpt.write_run_info(out_dir, scene, {
            "usd": outputs.usd, "checkpoint_every": control.checkpoint_every,
            "max_steps": control.max_steps, "deterministic": execution.deterministic,
            "assembly": execution.assembly, "stepping": execution.stepping, "vtk": outputs.vtk,
            "usd_thickness": outputs.usd_thickness, "usd_color": outputs.usd_color,
            "plot": outputs.plot, "usd_chunk_frames": outputs.usd_chunk_frames,
            "vtk_compress": outputs.vtk_compress})
    return _run(sim, out_dir, outputs, control)


def resume_run(out_dir: str | Path, device=None, *, use_graph: bool | None = None,
               control: RunControl = RunControl()) -> RunResult:
    """Continue the run in ``out_dir`` from its last checkpoint, with the same scene and options
    (``control`` supplies the stop and progress callbacks; steps and checkpoints come from
    run.json)."""
    out_dir = Path(out_dir)
    info = ckpt.read_run_info(out_dir)
    scene = parse_scene(info["scene"], info.get("source", str(out_dir / ckpt.RUN_FILE)))
    options = info.get("options", {})
    sim = Simulation(scene, device, use_graph=use_graph,
                     deterministic=options.get("deterministic", False),
                     assembly=options.get("assembly", "atomic"),
                     stepping=options.get("stepping", "auto"))
    ckpt.load_checkpoint(out_dir, sim)
    outputs = OutputOptions(**{k: options[k] for k in asdict(OutputOptions()) if k in options})
    control = RunControl(max_steps=options.get("max_steps"),
                         checkpoint_every=options.get("checkpoint_every"),
                         should_stop=control.should_stop, on_frame=control.on_frame,
                         keep_frames=control.keep_frames)
    return _run(sim, out_dir, outputs, control, resume_step=sim.step_count)
