"""Run a scene to completion, writing ``<name>.usd`` and ``series.csv`` frame by frame."""

from __future__ import annotations

import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import SimulationFailure
from .scene import Scene
from .series import SeriesWriter
from .simulation import Frame, Simulation


@dataclass
class RunResult:
    """What a run produced. ``failure`` is set when the simulation broke down (exit 3)."""

    scene: str
    device: str
    steps: int
    frames: list[Frame]
    wall_time: float  # [s], stepping and diagnostics, outputs included
    out_dir: Path | None
    files: list[Path] = field(default_factory=list)
    failure: SimulationFailure | None = None
    interrupted: bool = False

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.wall_time if self.wall_time > 0 else float("nan")

    def summary(self) -> str:
        last = self.frames[-1]
        lines = [f"{self.scene}: {self.steps} steps, {len(self.frames)} frames on {self.device} "
                 f"in {self.wall_time:.3f} s ({self.steps_per_second:,.0f} steps/s)",
                 f"t = {last.time:.6g} s: kinetic {last.kinetic:.6g} J, elastic {last.elastic:.6g} J,"
                 f" gravity {last.gravity:.6g} J, external work {last.external_work:.6g} J,"
                 f" total {last.total:.6g} J",
                 f"min det F {last.min_det_f:.6g}, probe displacement "
                 f"({last.probe_ux:.6g}, {last.probe_uy:.6g}) m"]
        if self.files:
            lines.append("wrote " + ", ".join(str(p) for p in self.files))
        return "\n".join(lines)


def run_scene(scene: Scene, device=None, out_dir: str | Path | None = None, usd: bool = True,
              use_graph: bool | None = None, max_steps: int | None = None) -> RunResult:
    """Simulate ``scene`` for its duration (or ``max_steps``), writing outputs into ``out_dir``.

    The output folder is created only once the model is built. A ``SimulationFailure`` is
    recorded in the result (not raised) after every frame up to it has been written; an
    interruption (KeyboardInterrupt, e.g. SIGINT/SIGTERM from the CLI) also keeps every frame.
    """
    sim = Simulation(scene, device, use_graph=use_graph)
    total = sim.total_steps if max_steps is None else min(max_steps, sim.total_steps)
    every = scene.time.output_every
    series = stage = None
    files: list[Path] = []
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        series = SeriesWriter(out_dir / "series.csv")
        files.append(series.path)
        if usd:
            from .usd import UsdWriter

            stage = UsdWriter(out_dir / f"{scene.name}.usd", scene.name, scene.mesh.triangles,
                              1.0 / (scene.time.dt * every))
            files.insert(0, stage.path)
    frames: list[Frame] = []
    result = RunResult(scene.name, str(sim.device), 0, frames, 0.0, out_dir, files)

    def record() -> None:
        frame = sim.diagnostics()
        frames.append(frame)
        if series is not None:
            series.write(frame)
        if stage is not None:
            x, v = sim.positions(), sim.velocities()
            if np.isfinite(x).all() and np.isfinite(v).all():
                stage.add_frame(frame.time, x, v, sim.energy_densities())
        sim.check(frame)

    start = wallclock.perf_counter()
    try:
        record()
        while sim.step_count < total:
            sim.step(min(every, total - sim.step_count))
            record()
    except SimulationFailure as failure:
        result.failure = failure
    except KeyboardInterrupt:
        result.interrupted = True
    finally:
        result.wall_time = wallclock.perf_counter() - start
        result.steps = sim.step_count
        if series is not None:
            series.close()
        if stage is not None:
            stage.save()
    return result
