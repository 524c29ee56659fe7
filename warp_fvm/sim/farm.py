"""Sweeps in batches, with one result per variant: the batch task, sweep.csv, resume.

A farmed sweep (``warp-fvm sweep ... --workers N | --cluster ADDRESS | --batch-size B``, or
``--resume DIR``) splits its variants into batches of consecutive indices; each batch is stacked
and run as one ``sweep.run_stacked`` (one set of launches), on a Dask worker (``cluster.py``) or
in this process (``run_local``). Unlike a plain ``run_sweep``, every variant ends on its own:

- ``DIR/sweep.json``: the plan (``sweep_plan.SweepPlan``: scene file, its SHA-256, the
  ``--set`` list, options), written first, so that ``--resume DIR`` rebuilds the same variants;
- ``DIR/<name>_<i>/result.json``: written (atomically) when variant i ended, ``done`` or
  ``failed`` (a physical failure, exit-3 kind: it is final, a rerun would fail the same way);
- ``DIR/sweep.csv``: one row per variant, appended (and flushed) by the client as they end, and
  rewritten sorted by variant at the end; columns ``variant, overrides``, the series columns of
  the last frame, ``failed`` (0/1), ``status`` (``done``, ``failed``, ``error``: could not be run
  after the retries, with the reason; ``missing``: not run, the sweep was interrupted) and
  ``reason``.

A variant that fails physically fails alone: ``run_batch`` records it and runs the rest of the
batch again without it, from the start (on the CPU their outputs are bit for bit the same, since
stacked variants do not interact). A batch skips the variants that already have a result.json,
so a retried batch or a resumed sweep runs only what is missing. The setup warnings
(``advice.scene_warnings``: dt above the critical step, ...) are those of variant 0, logged once
by the client (``setup_warnings``), not by every batch; a variant that does blow up is reported
``failed``. This module imports no Dask.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import os
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path

from ..core.diagnostics import SERIES_COLUMNS
from ..errors import SceneError
from ..io.layout import remove_partials
from ..io.safefile import atomic_write, output_errors
from ..io.scene_build import build_model
from .advice import scene_warnings
from .runner import OutputOptions
from .sweep import run_stacked
from .sweep_plan import SweepPlan, claimed, read_json

log = logging.getLogger("warp_fvm")

RESULT_FILE, TABLE_FILE = "result.json", "sweep.csv"
TABLE_COLUMNS = ("variant", "overrides", *SERIES_COLUMNS, "failed", "status", "reason")
FINAL = ("done", "failed")  # statuses that a resume keeps
MAX_RESULT_BYTES = 2**20  # a variant's result.json

# Batch size rule (docs/scaling.md; constants from benchmarks/cluster_scaling.py on the 2-core
# development CPU, benchmarks/results/cluster_scaling_cpu_dev2core.txt). A task has a fixed cost
# c0 (Dask round trip, stacking and capturing the model, opening files: 19-36 ms there); it stays
# under 5 % when the task lasts at least 19 c0 (MIN_TASK_SECONDS, from the highest c0 seen). A
# variant costs about its triangle-steps / STEP_RATE plus FRAME_SECONDS per output frame
# (diagnostics, checks, its series row, on the host; 0.07-0.35 ms measured). The CUDA values are
# estimates, no farmed GPU run was made for them: c0 assumed 0.2 s, the step rate that of a
# stacked batch of 3e5 triangles launched on an H200 (1.1e10, benchmarks/results/
# sweep_rate_h200.csv; resident 2.2e10), and a batch need not hold more than FILL_TRIANGLES
# triangles to fill one GPU.
MIN_TASK_SECONDS = {"cpu": 0.7, "cuda": 4.0}  # [s]
STEP_RATE = {"cpu": 6.0e7, "cuda": 1.0e10}  # [triangle-steps/s]
FRAME_SECONDS = 2.0e-4  # [s] per output frame of one variant (host)
FILL_TRIANGLES = 3.0e5


# -- batches ----------------------------------------------------------------------------------
def auto_batch_size(plan: SweepPlan, slots: int, cuda: bool = False) -> int:
    """Variants per batch: enough that a task lasts ``MIN_TASK_SECONDS`` (its fixed cost then
    stays under 5 %), at least what fills a GPU (``FILL_TRIANGLES``), and at most an equal
    share of the ``slots`` (devices working at once), so that every slot gets work."""
    kind = "cuda" if cuda else "cpu"
    scene = plan.variants[0][0]
    steps = scene.time.steps
    frames = steps // scene.time.output_every + 1
    seconds = scene.mesh.triangle_count * steps / STEP_RATE[kind] + frames * FRAME_SECONDS
    size = math.ceil(MIN_TASK_SECONDS[kind] / seconds)
    if cuda:
        size = max(size, math.ceil(FILL_TRIANGLES / scene.mesh.triangle_count))
    return max(1, min(size, math.ceil(len(plan.variants) / max(slots, 1))))


def setup_warnings(plan: SweepPlan) -> list[str]:
    """The setup warnings of variant 0 (the critical step of its model on the CPU: the batches
    build theirs on their workers)."""
    scene = plan.variants[0][0]
    return scene_warnings(scene, build_model(scene, "cpu").critical_dt(scene.integrator.method))


def plan_batches(indices: list[int], size: int) -> list[list[int]]:
    """Consecutive chunks of ``size`` variant indices."""
    return [indices[k:k + size] for k in range(0, len(indices), size)]


# -- results -----------------------------------------------------------------------------------
def make_row(i: int, overrides, status: str, frame=None, reason: str = "") -> dict:
    """One variant's result: ``frame`` the values of its last frame (``Frame.row()``)."""
    return {"variant": i, "overrides": list(overrides), "status": status,
            "frame": None if frame is None else list(frame), "reason": reason}


def write_result(folder: Path, row: dict) -> dict:
    text = json.dumps(row).encode("utf-8")
    atomic_write(folder / RESULT_FILE, lambda f: f.write(text), durable=True)
    return row


def read_result(folder: Path) -> dict | None:
    """The result.json of a variant folder (None when the variant has not ended)."""
    path = folder / RESULT_FILE
    if not (path.exists() or path.is_symlink()):
        return None
    try:
        row = read_json(path, MAX_RESULT_BYTES, "result.json")
    except SceneError:
        if path.is_file() and os.path.getsize(path) <= MAX_RESULT_BYTES:
            return None  # damaged: the variant runs again
        raise  # a special file or an oversized one: refused, naming it
    return row if row.get("status") in FINAL else None


def finished(plan: SweepPlan) -> dict[int, dict]:
    """The variants of ``plan`` that already ended (from their result.json)."""
    return {i: row for i in range(len(plan.variants))
            if (row := read_result(plan.folder(i))) is not None}


def run_batch(variants: list[tuple], out_dir, device=None, usd: bool = True,
              should_stop=None) -> list[dict]:
    """Run ``(index, scene, overrides)`` variants stacked (scenes named ``<name>_<index>``)
    into ``out_dir``; returns the rows of those that ended (with a result.json), including
    those that had ended before. A variant that fails physically is recorded ``failed`` and the
    others are run again without it; an interruption returns what has ended."""
    out_dir = Path(out_dir)
    rows, todo = {}, []
    for i, scene, overrides in variants:
        row = read_result(out_dir / scene.name)
        if row is not None:
            rows[i] = row
        else:
            todo.append((i, scene, overrides))
            if (out_dir / scene.name).is_dir():  # a killed attempt's partial files
                remove_partials(out_dir / scene.name, [scene.name])
    outputs = OutputOptions(usd=usd, plot=False)
    while todo:
        _, outcome = run_stacked(todo, device, out_dir, outputs, should_stop=should_stop,
                                 warn=False)
        if outcome.interrupted:
            break
        if outcome.failure is None:
            for k, (i, scene, overrides) in enumerate(todo):
                rows[i] = write_result(out_dir / scene.name,
                                       make_row(i, overrides, "done", outcome.last[k].row()))
            break
        k, failure = outcome.failure
        i, scene, overrides = todo.pop(k)
        rows[i] = write_result(out_dir / scene.name,
                               make_row(i, overrides, "failed", outcome.last[k].row(),
                                        f"simulation failed at {failure}"))
    return [rows[i] for i, _, _ in variants if i in rows]


# -- sweep.csv ---------------------------------------------------------------------------------
def _cells(row: dict) -> list:
    frame = row["frame"] or [""] * len(SERIES_COLUMNS)
    return [row["variant"], " ".join(row["overrides"]),
            *(repr(v) if isinstance(v, float) else v for v in frame),
            int(row["status"] != "done"), row["status"], row["reason"]]


class SweepTable:
    """``DIR/sweep.csv`` of a farmed sweep: the rows of ``rows`` (ended before), then each
    ``add``-ed row appended and flushed; ``close()`` rewrites it sorted by variant, with a
    ``missing`` row for each variant of ``plan`` that has none."""

    def __init__(self, plan: SweepPlan, rows: dict[int, dict]):
        self.plan, self.rows = plan, dict(rows)
        self.path = plan.out_dir / TABLE_FILE
        if self.path.is_symlink() or (self.path.exists() and not self.path.is_file()):
            raise SceneError("is not a regular file (a sweep writes its table here)",
                             str(self.path))
        with output_errors(self.path):
            self._file = open(self.path, "w", newline="", encoding="utf-8")
            self._csv = csv.writer(self._file, lineterminator="\n")
            self._csv.writerow(TABLE_COLUMNS)
            for i in sorted(self.rows):
                self._csv.writerow(_cells(self.rows[i]))
            self._file.flush()

    def add(self, row: dict) -> None:
        self.rows[row["variant"]] = row
        with output_errors(self.path):
            self._csv.writerow(_cells(row))
            self._file.flush()

    def close(self) -> None:
        if self._file.closed:
            return
        with output_errors(self.path):
            self._file.close()
        lines = [TABLE_COLUMNS] + [_cells(self.rows.get(i) or make_row(i, overrides, "missing"))
                                   for i, (_, overrides) in enumerate(self.plan.variants)]

        def write(f):
            text = io.StringIO()
            csv.writer(text, lineterminator="\n").writerows(lines)
            f.write(text.getvalue().encode("utf-8"))

        atomic_write(self.path, write, durable=True)


# -- the outcome -------------------------------------------------------------------------------
@dataclass
class FarmResult:
    """What a farmed sweep did. ``rows``: variant -> row of every variant that has one;
    ``ran``: variants that ended in this call; ``retries``: batches submitted again."""

    plan: SweepPlan
    device: str
    workers: int  # Dask workers; 0: batches run in this process
    batch_size: int
    batches: int
    rows: dict[int, dict] = field(default_factory=dict)
    ran: int = 0
    retries: int = 0
    wall_time: float = 0.0  # [s]
    interrupted: bool = False

    def count(self, status: str) -> int:
        if status == "missing":
            return len(self.plan.variants) - len(self.rows)
        return sum(r["status"] == status for r in self.rows.values())

    @property
    def failures(self) -> list[dict]:
        return [self.rows[i] for i in sorted(self.rows) if self.rows[i]["status"] != "done"]

    def summary(self) -> str:
        n = len(self.plan.variants)
        rate = self.ran / self.wall_time if self.wall_time > 0 else float("nan")
        where = f"on {self.workers} workers" if self.workers else "in this process"
        return (f"{self.plan.name}: {n} variants in batches of {self.batch_size} {where} "
                f"({self.device}): {self.ran} run in "
                f"{self.wall_time:.3f} s ({rate:.3g} variants/s); {self.count('done')} done, "
                f"{self.count('failed')} failed, {self.count('error')} error, "
                f"{self.count('missing')} missing\nwrote {self.plan.out_dir}/"
                f"{self.plan.name}_<i>/ and {self.plan.out_dir / TABLE_FILE}")


@dataclass
class Progress:
    """Counts for a progress display: variants done, failed, error, in flight (running) of
    ``total``; ``ran`` ended in this call over ``elapsed`` [s]."""

    total: int
    done: int
    failed: int
    error: int
    running: int
    ran: int
    elapsed: float

    @property
    def rate(self) -> float:
        """Variants ended per second in this call."""
        return self.ran / self.elapsed if self.elapsed > 0 else 0.0


def progress_of(result: FarmResult, running: int, start: float) -> Progress:
    return Progress(len(result.plan.variants), result.count("done"), result.count("failed"),
                    result.count("error"), running, result.ran,
                    wallclock.perf_counter() - start)


def run_local(plan: SweepPlan, device=None, *, should_stop=None, on_progress=None) -> FarmResult:
    """Run the missing variants of ``plan`` batch after batch in this process (no Dask), the
    folder locked meanwhile (``claimed``)."""
    with claimed(plan):
        return _run_local(plan, device, should_stop, on_progress)


def _run_local(plan: SweepPlan, device, should_stop, on_progress) -> FarmResult:
    for message in setup_warnings(plan):
        log.warning(message)
    rows = finished(plan)
    todo = [i for i in range(len(plan.variants)) if i not in rows]
    size = plan.batch_size or len(todo) or 1
    batches = plan_batches(todo, size)
    result = FarmResult(plan, str(device), 0, size, len(batches), rows)
    table = SweepTable(plan, rows)
    start = wallclock.perf_counter()
    try:
        for batch in batches:
            got = run_batch([(i, *plan.variants[i]) for i in batch], plan.out_dir, device,
                            plan.usd, should_stop)
            for row in got:
                table.add(row)
                result.rows[row["variant"]] = row
            result.ran += len(got)
            if on_progress is not None:
                on_progress(progress_of(result, 0, start))
            if len(got) < len(batch):  # interrupted inside the batch
                result.interrupted = True
                break
    except KeyboardInterrupt:
        result.interrupted = True
    finally:
        table.close()
        result.wall_time = wallclock.perf_counter() - start
    return result
