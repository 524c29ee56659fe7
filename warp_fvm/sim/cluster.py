"""Farmed sweeps on Dask (``pip install warp-fvm[cluster]``): one task per batch of variants.

``connect(workers=N)`` starts a local cluster of N worker processes (one device each: the CPU,
or ``gpus_per_worker`` GPUs made visible to it with ``CUDA_VISIBLE_DEVICES``); ``connect(address)``
joins a running scheduler (``tcp://host:8786``, or a scheduler file), whose workers were started
by the user (``dask worker`` / ``dask cuda worker``, one GPU each, with the output folder on a
shared file system). ``run_on_cluster`` submits ``batch_task`` for each batch of
``sweep_plan.SweepPlan`` (at most ``window`` tasks in flight), writes each variant's row into
``sweep.csv`` as its batch returns, and retries a batch that raised or whose worker died on
another worker, up to ``retries`` times, before recording its variants as ``error`` with the
reason. Physical failures are handled inside the batch (``farm.run_batch``).

On a cluster started here, the scheduler is told to give up on a task at the first worker death
(``allowed-failures = 0``: the client does the bounded retries) and to send a worker one task at
a time (``worker-saturation = 1.0``: a dying worker takes only the batch it runs).
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import queue
import threading
import time as wallclock
import uuid
from collections import deque

from ..errors import SceneError
from .farm import (FarmResult, SweepTable, auto_batch_size, finished, make_row, plan_batches,
                   progress_of, read_result, run_batch, setup_warnings)
from .sweep_plan import SweepPlan, claimed

log = logging.getLogger("warp_fvm")


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise SceneError("needs Dask: pip install 'warp-fvm[cluster]'", None,
                         "--cluster/--workers") from None
    return distributed


class Farm:
    """A Dask client, and the local cluster when this process started it (closed by ``close``)."""

    def __init__(self, client, cluster=None):
        self.client, self.cluster = client, cluster

    @property
    def slots(self) -> int:
        """Tasks the workers run at once (their threads: one per device)."""
        info = self.client.scheduler_info(n_workers=-1)["workers"]
        return sum(w.get("nthreads", 1) for w in info.values())

    def workers(self) -> list[str]:
        return list(self.client.scheduler_info(n_workers=-1)["workers"])

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def connect(address: str | None = None, workers: int | None = None, *,
            gpus_per_worker: int = 1, cuda: bool = False, timeout: float = 30.0) -> Farm:
    """A ``Farm`` on the scheduler at ``address`` (a ``tcp://`` address or a scheduler file;
    SceneError if it does not answer within ``timeout`` [s]), or on a new local cluster of
    ``workers`` processes (waited for up to 4 × ``timeout``); ``cuda``: worker k sees GPUs
    k·g … k·g + g − 1 (g = ``gpus_per_worker``) and runs g tasks at once, one per GPU."""
    distributed = _import_distributed()
    import dask

    if address is not None:
        from pathlib import Path

        kw = {"scheduler_file": address} if Path(address).is_file() else {"address": address}
        try:
            return Farm(distributed.Client(timeout=timeout, **kw))
        except (OSError, TimeoutError) as exc:
            raise SceneError(f"cannot reach the Dask scheduler ({exc})", None, "--cluster",
                             address) from None
    threads = gpus_per_worker if cuda else 1
    specs = {}
    for k in range(workers):
        env = {"OMP_NUM_THREADS": "1"}
        if cuda:
            env["CUDA_VISIBLE_DEVICES"] = ",".join(str(k * threads + j) for j in range(threads))
        specs[k] = {"cls": distributed.Nanny,
                    "options": {"nthreads": threads, "env": env, "silence_logs": logging.ERROR}}
    with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                          "distributed.scheduler.worker-saturation": 1.0}):
        cluster = distributed.SpecCluster(
            workers=specs, silence_logs=logging.ERROR,
            scheduler={"cls": distributed.Scheduler,
                       "options": {"dashboard": False, "dashboard_address": ":0"}})
    client = distributed.Client(cluster)
    client.wait_for_workers(workers, timeout=4 * timeout)
    client.register_plugin(_ignore_sigint_plugin(distributed), name="warp-fvm-ignore-sigint")
    return Farm(client, cluster)


def _ignore_sigint_plugin(distributed):
    """A worker plugin that makes local workers (and their restarts) ignore SIGINT: Ctrl-C on a
    terminal reaches the whole process group, and only the client should act on it (it stops
    the sweep, then closes the cluster)."""

    class IgnoreSigint(distributed.WorkerPlugin):
        def setup(self, worker):
            import signal
            import threading

            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)

    return IgnoreSigint()


# -- the task (runs on a worker) ---------------------------------------------------------------
_SLOTS: queue.Queue | None = None  # the CUDA ordinals of this worker process, one per thread
_LOCK = threading.Lock()
_WARM: set = set()


@contextlib.contextmanager
def _device(device: str):
    """``cpu``, or a free one of this worker's GPUs (``cuda:k``) for the task's duration."""
    global _SLOTS
    if not device.startswith("cuda"):
        yield "cpu"
        return
    with _LOCK:
        if _SLOTS is None:
            import warp as wp
            from distributed import get_worker

            _SLOTS = queue.Queue()
            for k in range(max(1, min(get_worker().state.nthreads,
                                      wp.get_cuda_device_count()))):
                _SLOTS.put(k)
    k = _SLOTS.get()
    try:
        yield f"cuda:{k}"
    finally:
        _SLOTS.put(k)


def _warm_up(scene, device) -> None:
    """Compile (or load from Warp's kernel cache) the kernels of ``scene`` once per worker
    process and device, under a file lock beside the cache: workers sharing a cache do not
    compile the same module at once, the others then load it."""
    import fcntl
    from pathlib import Path

    import warp as wp

    from .sweep import stacked_simulation

    key = (str(device), scene.precision, scene.material.name)
    with _LOCK:
        if key in _WARM:
            return
        lock = Path(wp.config.kernel_cache_dir or ".") / "warp_fvm_compile.lock"
        lock.parent.mkdir(parents=True, exist_ok=True)
        with open(lock, "w") as f:
            fcntl.flock(f, fcntl.LOCK_EX)
            try:
                sim = stacked_simulation([scene], device)
                sim.step(1)
                sim.frames()
                wp.synchronize_device(device)
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)
        _WARM.add(key)


def batch_task(variants: list[tuple], out_dir: str, device: str = "cpu",
               usd: bool = True) -> dict:
    """Run one batch of ``(index, scene, overrides)`` on this worker (``farm.run_batch``):
    ``{"rows", "worker", "seconds"}``; an exception is returned as ``"error"`` (its type and
    message) with the rows that ended, so that the client can retry on another worker."""
    import warp as wp

    from ..runtime import quiet

    start = wallclock.perf_counter()
    try:
        from distributed import get_worker

        worker = get_worker().address
    except ValueError:  # not on a worker (tests call it directly)
        worker = None
    quiet()
    wp.init()
    try:
        with _device(device) as dev:
            _warm_up(variants[0][1], dev)
            rows = run_batch(variants, out_dir, dev, usd)
        return {"rows": rows, "worker": worker, "seconds": wallclock.perf_counter() - start}
    except Exception as exc:  # noqa: BLE001 - reported to the client, which retries
        from pathlib import Path

        rows = [r for i, s, _ in variants if (r := read_result(Path(out_dir) / s.name))]
        return {"rows": rows, "worker": worker, "error": f"{type(exc).__name__}: {exc}",
                "seconds": wallclock.perf_counter() - start}


# -- the client --------------------------------------------------------------------------------
def run_on_cluster(plan: SweepPlan, farm: Farm, device: str = "cpu", *, retries: int = 2,
                   window: int | None = None, should_stop=None, on_progress=None,
                   on_result=None, poll: float = 0.05) -> FarmResult:
    """Run the missing variants of ``plan`` as batch tasks on ``farm``; see the module doc.

    window: tasks in flight (default twice the worker threads). should_stop(): polled every
    ``poll`` [s]; once true, nothing more is submitted, the queued tasks are cancelled and the
    running ones are waited for (their variants are kept); a ``KeyboardInterrupt`` (a second
    signal) cancels them all at once. on_progress(farm.Progress): after each task and every
    second; on_result(task output): after each task (tests, benchmarks). The folder is locked
    meanwhile (``sweep_plan.claimed``)."""
    with claimed(plan):
        return _run_on_cluster(plan, farm, device, retries, window, should_stop, on_progress,
                               on_result, poll)


def _run_on_cluster(plan, farm, device, retries, window, should_stop, on_progress, on_result,
                    poll) -> FarmResult:
    from distributed import as_completed

    for message in setup_warnings(plan):
        log.warning(message)
    rows = finished(plan)
    todo = [i for i in range(len(plan.variants)) if i not in rows]
    slots = max(farm.slots, 1)
    size = plan.batch_size or auto_batch_size(plan, slots, device.startswith("cuda"))
    pending = deque((batch, 1, None) for batch in plan_batches(todo, size))
    result = FarmResult(plan, device, len(farm.workers()), size, len(pending), rows)
    table = SweepTable(plan, rows)
    window = window or 2 * slots
    inflight, tag, serial = {}, uuid.uuid4().hex[:8], itertools.count()
    done_queue = as_completed()
    start = last_shown = wallclock.perf_counter()

    def submit(batch, attempt, avoid=None):
        # A retry goes to the other workers only: a loose restriction would let the scheduler
        # (work stealing) hand it back to the worker it failed on while the others are busy.
        others = [w for w in farm.workers() if w != avoid] if avoid else []
        payload = [(i, *plan.variants[i]) for i in batch]
        future = farm.client.submit(
            batch_task, payload, str(plan.out_dir), device, plan.usd, pure=False,
            key=f"warp-fvm-{plan.name}-{batch[0]}-{attempt}-{next(serial)}-{tag}",
            **({"workers": others, "allow_other_workers": False} if others else {}))
        inflight[future] = (batch, attempt, frozenset(others))
        done_queue.add(future)

    def rescue():  # a retry bound to workers that have all left since: any worker may run it
        if not any(allowed for *_, allowed in inflight.values()):
            return  # (no scheduler round trip in the common case)
        live = set(farm.workers())
        for future, (batch, attempt, allowed) in list(inflight.items()):
            if allowed and not allowed & live:
                log.warning("batch of variants %s-%s: its workers left; resubmitted to any",
                            batch[0], batch[-1])
                future.cancel()
                del inflight[future]
                submit(batch, attempt)

    def show():
        if on_progress is not None:
            running = sum(len(b) for b, *_ in list(inflight.values())[:slots])
            on_progress(progress_of(result, running, start))

    def stop():  # cancel what no worker has started; the running batches end
        result.interrupted = True
        pending.clear()
        busy = {key for keys in farm.client.processing().values() for key in keys}
        for future in [f for f in inflight if f.key not in busy]:
            future.cancel()
            del inflight[future]

    try:
        while inflight or pending:
            if not result.interrupted and should_stop is not None and should_stop():
                stop()
            while pending and len(inflight) < window:
                submit(*pending.popleft())
            if not done_queue.has_ready():
                wallclock.sleep(poll)
                if wallclock.perf_counter() - last_shown > 1.0:
                    rescue()
                    show()
                    last_shown = wallclock.perf_counter()
                continue
            for future in done_queue.next_batch(block=False):
                if future not in inflight:  # cancelled
                    continue
                batch, attempt, _ = inflight.pop(future)
                try:
                    out = future.result()
                except Exception as exc:  # noqa: BLE001 - KilledWorker, CommClosedError, ...
                    out = {"rows": [], "worker": None, "error": f"{type(exc).__name__}: {exc}"}
                if on_result is not None:
                    on_result(out)
                for row in out["rows"]:
                    if row["variant"] not in result.rows:
                        table.add(row)
                        result.rows[row["variant"]] = row
                        result.ran += 1
                missing = [i for i in batch if i not in result.rows]
                if "error" in out and missing and not result.interrupted:
                    _retry_or_give_up(out, missing, attempt, retries, plan, table, result,
                                      lambda b, a, w=out["worker"]: pending.appendleft((b, a, w)))
            show()
    except KeyboardInterrupt:
        result.interrupted = True
        for future in list(inflight):
            future.cancel()
    finally:
        if result.interrupted:  # a cancelled task may have ended before it was cancelled
            for i in todo:
                if i not in result.rows and (row := read_result(plan.folder(i))) is not None:
                    table.add(row)
                    result.rows[i] = row
                    result.ran += 1
        table.close()
        result.wall_time = wallclock.perf_counter() - start
    return result


def _retry_or_give_up(out, missing, attempt, retries, plan, table, result, again) -> None:
    """Submit ``missing`` again (``again(batch, attempt)``) or record them as ``error``."""
    reason = " ".join(out["error"].split())[:300]
    span = f"variants {missing[0]}-{missing[-1]}" if len(missing) > 1 else f"variant {missing[0]}"
    if attempt <= retries:
        log.warning("batch of %s: %s; retrying on another worker (attempt %d of %d)", span,
                    reason, attempt + 1, retries + 1)
        result.retries += 1
        again(missing, attempt + 1)
        return
    log.warning("batch of %s: %s; giving up after %d attempts", span, reason, attempt)
    for i in missing:
        row = make_row(i, plan.variants[i][1], "error",
                       reason=f"{reason} ({attempt} attempts)")
        table.add(row)
        result.rows[i] = row
