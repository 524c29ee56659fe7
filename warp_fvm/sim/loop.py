"""The run loop shared by single runs and sweeps: step to each output frame, record, check.

At each output frame: the frames of every variant are computed on the device, the recorders
write them, each variant is checked (``checks.FailureDetector``; the first failing variant ends
the loop), a static scene is tested for rest, and the ``after_checks`` recorders (checkpoints)
run. A failure, an interruption (``KeyboardInterrupt`` or ``should_stop()``) or rest ends the
loop between two frames, with every completed frame recorded; the recorders are always closed.
"""

from __future__ import annotations

import logging
import time as wallclock
from dataclasses import dataclass, field

from ..errors import SimulationFailure

log = logging.getLogger("warp_fvm")


@dataclass
class LoopOutcome:
    """What ``run_loop`` did. ``frames``: frames of variant 0 (all, or the first and the latest
    with ``keep_frames=False``); ``last``: the latest frame of each variant."""

    frames: list = field(default_factory=list)
    last: list = field(default_factory=list)
    frame_count: int = 0
    failure: tuple[int, SimulationFailure] | None = None  # (variant, failure)
    interrupted: bool = False
    at_rest: bool | None = None
    wall_time: float = 0.0
    steps_run: int = 0


def run_loop(sim, recorders, *, total: int, write_first: bool = True, should_stop=None,
             keep_frames: bool = True, static_tolerance: float | None = None,
             flush_seconds: float = 5.0) -> LoopOutcome:
    """Advance ``sim`` to step ``total`` frame by frame (``output_every`` steps each).

    write_first: record the current frame before stepping (a resumed run has it already).
    static_tolerance: stop once the body is at rest (``Simulation.at_rest``).
    """
    every = sim.output_every
    out = LoopOutcome(at_rest=False if static_tolerance is not None else None)
    first_step = sim.step_count
    now = [wallclock.perf_counter()]
    before = [r for r in recorders if not r.after_checks]
    after = [r for r in recorders if r.after_checks]

    def keep(frames) -> None:
        if not keep_frames and len(out.frames) > 1:
            out.frames.pop()  # keep only the first and the latest frame: memory stays flat
        out.frames.append(frames[0])
        out.last = frames
        out.frame_count += 1

    def record() -> None:
        frames = sim.frames()
        keep(frames)
        for r in before:
            r.record(sim, frames)
        if wallclock.perf_counter() - now[0] > flush_seconds:
            for r in recorders:
                r.flush()
            now[0] = wallclock.perf_counter()
        for i, frame in enumerate(frames):
            try:
                sim.check(frame, i)
            except SimulationFailure as failure:
                out.failure = (i, failure)
                raise
        if static_tolerance is not None and sim.at_rest(frames[0], static_tolerance):
            out.at_rest = True
        for r in after:
            r.record(sim, frames)

    start = wallclock.perf_counter()
    try:
        if write_first:
            record()
        else:
            keep(sim.frames())
        while sim.step_count < total and not out.at_rest:
            if should_stop is not None and should_stop():
                raise KeyboardInterrupt
            sim.step(min(every, total - sim.step_count))
            record()
        if sim.step_count >= total or out.at_rest:
            for i, frame in enumerate(out.last):
                try:
                    sim.detectors[i].finish(frame, sim, i)
                except SimulationFailure as failure:
                    out.failure = (i, failure)
                    raise
    except SimulationFailure:
        pass
    except KeyboardInterrupt:
        out.interrupted = True
        for r in recorders:
            r.interrupted(sim, out.last)
    finally:
        out.wall_time = wallclock.perf_counter() - start
        out.steps_run = sim.step_count - first_step
        stats = sim.solver.stats
        if stats is not None and stats.steps:
            log.info("%s: %s", sim.name, stats)
        for r in recorders:
            r.close()
    return out
