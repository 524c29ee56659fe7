"""Run a scene to completion into a run folder: ``<name>.usd``, ``series.csv``, ``energy.png``.

Nothing is lost: each CSV row is flushed as it is made, the USD stage's open chunk (its value
clips, ``io/usd_clips.py``) and the VTU index are saved every ``flush_seconds`` and at the end,
and the final files are renamed into place. A failure, an interruption, ``should_stop()`` or a
write error ends the loop between two frames, with every completed frame written. With
``checkpoint_every = N`` the state is saved every N frames (and on interruption), each time
after every output holds that frame on disk (``recorders.py``: the durability rule);
``resume_run(DIR)`` continues from the last checkpoint, cutting every output back to it, so
that after a kill at any moment the resumed files equal those of an uninterrupted run.

The run folder (``io/layout.py``) is locked while a run or a resume writes to it; a run into a
folder that holds another run's files replaces them only with ``overwrite`` (it deletes exactly
the layout's files first); a checkpoint is restored only into the run of its run.json.

Options come in three groups: ``OutputOptions`` (what is written), ``ExecutionOptions`` (how the
device runs it) and ``RunControl`` (how long, checkpoints, stop and progress callbacks).
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

from .. import interrupts
from ..errors import OutputError, SceneError, SimulationFailure
from ..io import checkpoint as ckpt
from ..io import layout
from ..io.scene import Scene
from ..io.series import probe_columns
from .advice import scene_warnings
from .loop import close_all, run_loop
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
    output_error: OutputError | None = None  # a file could not be written (exit 4)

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
    (``resume_step``: continue the existing files up to that step). Those made before one
    that fails to open are closed again."""
    out_dir.mkdir(parents=True, exist_ok=True)
    every = scene.time.output_every
    resume_time = None if resume_step is None else resume_step * scene.time.dt
    extra = probe_columns(prefix for prefix, _ in scene.probe_points[1:])
    makers = []
    if outputs.usd:
        makers.append(lambda: UsdRecorder(
            out_dir / f"{scene.name}.usd", scene.name, scene.mesh.triangles,
            scene.time.frames_per_second, every, thickness=outputs.usd_thickness or 0.0,
            color=outputs.usd_color, variant=variant, chunk_frames=outputs.usd_chunk_frames,
            resume_frame=(None if resume_step is None else frame_index(resume_step, every))))
    makers.append(lambda: SeriesRecorder(out_dir / "series.csv", variant, resume_step, extra))
    if outputs.vtk:
        makers.append(lambda: VtkRecorder(out_dir, scene.name, scene.mesh.vertices,
                                          scene.mesh.triangles, variant=variant,
                                          resume_time=resume_time,
                                          compress=outputs.vtk_compress))
    recorders = []
    try:
        for make in makers:
            recorders.append(make())
    except BaseException:
        try:
            close_all(recorders)
        except Exception:  # noqa: BLE001 (the first error is the one to report)
            pass
        raise
    return recorders


def _run(sim: Simulation, out_dir: Path | None, outputs: OutputOptions, control: RunControl,
         *, resume_step: int | None = None, run_hash: str | None = None,
         fresh: bool = False) -> RunResult:
    """The run loop with the recorders of ``out_dir``. ``fresh``: a new run, whose files are
    deleted again when it is stopped (a signal, a write error) before its first frame."""
    scene = sim.scene
    total = sim.total_steps if control.max_steps is None else min(control.max_steps,
                                                                  sim.total_steps)
    recorders = []
    try:
        with interrupts.critical():
            if out_dir is not None:
                recorders = scene_recorders(scene, out_dir, outputs, resume_step=resume_step)
    except BaseException:
        if fresh:
            layout.remove_run(out_dir, [scene.name])
        raise
    files = [p for r in recorders for p in r.files]
    if out_dir is not None and control.checkpoint_every is not None:
        recorders.append(CheckpointRecorder(out_dir, control.checkpoint_every,
                                            scene.time.output_every, outputs=list(recorders),
                                            run_hash=run_hash))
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
    result = RunResult(scene.name, str(sim.device), sim.step_count, outcome.frames,
                       outcome.wall_time, sim.critical_dt(), sim.explicit_method, out_dir,
                       files + (plot.files if plot is not None else []),
                       None if outcome.failure is None else outcome.failure[1],
                       outcome.interrupted, outcome.steps_run, outcome.frame_count,
                       outcome.at_rest, str(stats) if stats is not None and stats.steps else None)
    result.output_error = outcome.output_error
    if out_dir is not None and outcome.output_error is not None:
        layout.remove_partials(out_dir, [scene.name])
    return result


def _simulation(scene: Scene, device, **options) -> Simulation:
    """``Simulation(scene, device, ...)``; a model too large for the memory is an input error."""
    try:
        return Simulation(scene, device, **options)
    except (MemoryError, RuntimeError) as exc:
        if isinstance(exc, RuntimeError) and not str(exc).startswith("Failed to allocate"):
            raise  # (Warp's words when a device allocation fails)
        raise SceneError(f"the model ({scene.mesh.triangle_count:,} triangles) does not fit in "
                         f"the memory of this machine or device", scene.source, "mesh") from None


def run_options(outputs: OutputOptions, execution: ExecutionOptions,
                control: RunControl) -> dict:
    """The ``options`` of run.json."""
    return {"usd": outputs.usd, "checkpoint_every": control.checkpoint_every,
            "max_steps": control.max_steps, "deterministic": execution.deterministic,
            "assembly": execution.assembly, "stepping": execution.stepping, "vtk": outputs.vtk,
            "usd_thickness": outputs.usd_thickness, "usd_color": outputs.usd_color,
            "plot": outputs.plot, "usd_chunk_frames": outputs.usd_chunk_frames,
            "vtk_compress": outputs.vtk_compress}


def claim_folder(out_dir: Path, name: str, overwrite: bool) -> None:
    """Make the locked ``out_dir`` ready for a new run of scene ``name``: ``SceneError`` when it
    holds a sweep, or another run and not ``overwrite``; with ``overwrite`` that run's files
    are deleted first (``layout.remove_run``)."""
    if (out_dir / "sweep.csv").exists():
        raise SceneError("holds a sweep (sweep.csv): choose another output folder",
                         str(out_dir))
    existing = [p for p in layout.holds_run(out_dir, [name]) if not layout.is_partial(p)]
    if existing and not overwrite:
        raise SceneError(f"holds another run ({', '.join(p.name for p in existing[:3])}"
                         f"{', ...' if len(existing) > 3 else ''}): resume it, replace it with "
                         f"--overwrite, or choose another folder", str(out_dir))
    layout.remove_run(out_dir, [name])  # (and the partial files a killed run left)


def run_scene(scene: Scene, device=None, out_dir: str | Path | None = None, *,
              outputs: OutputOptions = OutputOptions(),
              execution: ExecutionOptions = ExecutionOptions(),
              control: RunControl = RunControl(), overwrite: bool = True) -> RunResult:
    """Simulate ``scene`` for its duration (or ``control.max_steps``), writing ``outputs`` into
    ``out_dir`` (none when it is None).

    The output folder is created only once the model is built, and locked while the run writes
    there (``SceneError`` naming the holder when another run has it). A folder that holds
    another run's files is refused (``SceneError``) unless ``overwrite`` (the default here; the
    CLI asks for ``--overwrite``), which deletes exactly those files first. A
    ``SimulationFailure`` is recorded in the result (not raised) after every frame up to it has
    been written; so is an ``OutputError`` (a file could not be written).
    """
    if out_dir is not None:
        out_dir = layout.check_out_dir(out_dir, "out_dir")
    sim = _simulation(scene, device, use_graph=execution.use_graph,
                      deterministic=execution.deterministic, assembly=execution.assembly,
                      stepping=execution.stepping)
    for message in scene_warnings(sim.scene, sim.critical_dt()):
        log.warning(message)
    if out_dir is None:
        return _run(sim, None, outputs, control)
    lock = layout.RunLock(out_dir, "run")
    with interrupts.critical():
        lock.acquire()
    wrote = False
    try:
        with interrupts.critical():  # run.json: how to rebuild this run (resume, render)
            claim_folder(out_dir, scene.name, overwrite)
            info = ckpt.write_run_info(out_dir, scene, run_options(outputs, execution, control))
            wrote = True
        return _run(sim, out_dir, outputs, control, run_hash=ckpt.run_hash(info), fresh=True)
    except BaseException:
        if wrote and not any((out_dir / f).exists() for f in ("series.csv",
                                                              "series.csv.partial")):
            layout.remove_run(out_dir, [scene.name])  # stopped before its recorders began
        raise
    finally:
        lock.release()


def resume_run(out_dir: str | Path, device=None, *, use_graph: bool | None = None,
               control: RunControl = RunControl()) -> RunResult:
    """Continue the run in ``out_dir`` from its last checkpoint, with the same scene and options
    (``control`` supplies the stop and progress callbacks; steps and checkpoints come from
    run.json). A run started with checkpoints but stopped before its first one starts over.
    The folder is locked meanwhile."""
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise SceneError("no such run folder", str(out_dir))
    ckpt.read_run_info(out_dir)  # a run folder (before locking it)
    lock = layout.RunLock(out_dir, "resume")
    with interrupts.critical():
        lock.acquire()
    try:
        info = ckpt.read_run_info(out_dir)
        scene = ckpt.scene_of_run(info, out_dir)
        options = info.get("options", {})
        sim = _simulation(scene, device, use_graph=use_graph,
                          deterministic=options.get("deterministic", False),
                          assembly=options.get("assembly", "atomic"),
                          stepping=options.get("stepping", "auto"))
        total = sim.total_steps if options.get("max_steps") is None else min(
            options["max_steps"], sim.total_steps)
        hash_ = ckpt.run_hash(info)
        resume_step = None
        if (out_dir / ckpt.CHECKPOINT_FILE).exists():
            ckpt.load_checkpoint(out_dir, sim, hash_, total_steps=total)
            resume_step = sim.step_count
        elif options.get("checkpoint_every") is None:
            raise SceneError("no checkpoint to resume from (the run was made without "
                             "--checkpoint-every)", str(out_dir / ckpt.CHECKPOINT_FILE))
        else:  # stopped before its first checkpoint: start over
            log.info("%s: no checkpoint saved yet: the run starts over", out_dir)
            with interrupts.critical():
                layout.remove_run(out_dir, [scene.name], keep=(ckpt.RUN_FILE,))
        layout.remove_partials(out_dir, [scene.name])
        outputs = OutputOptions(**{k: options[k] for k in asdict(OutputOptions())
                                   if k in options})
        control = RunControl(max_steps=options.get("max_steps"),
                             checkpoint_every=options.get("checkpoint_every"),
                             should_stop=control.should_stop, on_frame=control.on_frame,
                             keep_frames=control.keep_frames)
        return _run(sim, out_dir, outputs, control, resume_step=resume_step, run_hash=hash_)
    finally:
        lock.release()
