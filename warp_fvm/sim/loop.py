"""The run loop shared by single runs and sweeps: step to each output frame, record, check.

At each output frame: the frames of every variant are computed on the device, the recorders
write them, each variant is checked (``checks.FailureDetector``; the first failing variant ends
the loop), a static scene is tested for rest, and the ``after_checks`` recorders (checkpoints)
run. A failure, an interruption (``KeyboardInterrupt`` or ``should_stop()``), a write error
(``OutputError``: the disk is full, ...) or rest ends the loop between two frames, with every
completed frame recorded; the recorders are always closed (each of them, whatever the others
raise). Recording a frame is a ``critical()`` section and closing comes after ``closing()``
(``warp_fvm.interrupts``): under the CLI's signal handling a signal never cuts a frame's
record or the closing of the files.
"""

from __future__ import annotations

import logging
import time as wallclock
from dataclasses import dataclass, field

from .. import interrupts
from ..errors import OutputError, SimulationFailure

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
    output_error: OutputError | None = None  # a file could not be written (exit 4)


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
        with interrupts.critical():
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
            at_frame[0] = True  # (before a held signal is raised at the end of the section)

    start = wallclock.perf_counter()
    at_frame = [False]  # the state is that of the last recorded frame
    try:
        with interrupts.running():
            if write_first:
                record()
            else:
                keep(sim.frames())
                at_frame[0] = True
            while sim.step_count < total and not out.at_rest:
                if should_stop is not None and should_stop():
                    raise KeyboardInterrupt
                at_frame[0] = False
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
    except OutputError as err:
        out.output_error = err
    except KeyboardInterrupt:
        interrupts.closing()
        out.interrupted = True
        for r in recorders:
            try:
                r.interrupted(sim, out.last if at_frame[0] else [])
            except OutputError as err:
                out.output_error = out.output_error or err
                break
    finally:
        interrupts.closing()
        out.wall_time = wallclock.perf_counter() - start
        out.steps_run = sim.step_count - first_step
        stats = sim.solver.stats
        if stats is not None and stats.steps:
            log.info("%s: %s", sim.name, stats)
        close_all(recorders, out)
    return out


def close_all(recorders, out: LoopOutcome | None = None) -> None:
    """Close every recorder, in order, whatever the others raise: the first ``OutputError``
    goes into ``out.output_error`` (or is raised at the end without ``out``); any other
    exception is raised at the end."""
    first, other = None, None
    for r in recorders:
        try:
            r.close()
        except OutputError as err:
            first = first or err
        except Exception as exc:  # noqa: BLE001 (raised once every file is closed)
            other = other or exc
    if out is not None and first is not None:
        out.output_error = out.output_error or first
        first = None
    if other is not None:
        raise other
    if first is not None:
        raise first
