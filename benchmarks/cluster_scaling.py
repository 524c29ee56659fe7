"""Variants/s of a farmed sweep against the number of Dask workers, and the overhead per task
(docs/scaling.md explains each part and the batch-size rule).

Variants: ``cantilever_traction`` (float32, series.csv only) on --cells cells for --duration s
(dt = 5e-4 s, a frame every 10), Young's moduli 1e5..2e5 Pa; a local cluster's worker is one
process with one device (a CPU core, or a GPU with ``--device cuda``). Parts: 0. the client's
cost of a variant; 1. a no-op task's round trip and rate; 2. the fixed cost c0 of a task (one
variant, one step) and c1 per variant (frames every 10 and every 50 steps); 3. --variants in
batches of --batch on each W of --workers, and without Dask; 4. cProfile of one batch of 16.
Times are the best of --repeats. Writes one CSV of all rows.
"""

import cProfile
import logging
import os
import pstats
import shutil
import tempfile
import time
from pathlib import Path

import cloudpickle
import numpy as np

import harness
from warp_fvm.sim.cluster import batch_task, connect, run_on_cluster
from warp_fvm.sim.farm import SweepPlan, auto_batch_size, run_batch, run_local

OPTIONS = {"--workers": "1,2", "--variants": 64, "--cells": "50x12", "--duration": 0.5,
           "--batch-sizes": "1,2,4,8,16", "--batch": 8, "--repeats": 5}
PROFILED = {"Frame.row (dataclasses.asdict)": ("diagnostics.py", "row"),  # (file, function)
            **{f"Simulation.{f}": ("simulation.py", f) for f in ("check", "step", "frames")}}
TASKS = harness.Table(("b", 8, ""), ("client s", 10, ".4f"), ("in task s", 10, ".4f"),
                      ("(t - c0)/b", 11, ".4f"))
SCALING = harness.Table(("workers", 8, ""), ("seconds", 8, ".3f"), ("variants/s", 11, ".3g"),
                        ("tri-steps/s", 12, ".3g"), ("speed-up", 9, ""))


def plan(a, out, n, duration=None, batch=None, every=10):
    """The sweep of ``n`` variants of --cells cells for ``duration`` [s] (default --duration)."""
    nx, ny = a.cells.split("x")
    young = ",".join(f"{e:.6g}" for e in np.linspace(1e5, 2e5, n))
    return SweepPlan.create("cantilever_traction", [
        f"mesh.cells=[{nx},{ny}]", 'precision="float32"', "time.dt=5e-4",
        f"time.duration={duration or a.duration}", f"time.output_every={every}",
        f"material.young=[{young}]"], out, usd=False, batch_size=batch)


def dask_costs(farm, count=1000):
    """The median wall time [s] of 100 no-op tasks, each submitted and gathered alone, and no-op
    tasks per second when ``count`` are submitted at once (the scheduler's rate here)."""
    def submit():
        return farm.client.submit(lambda: None, pure=False)  # a no-op task

    round_trip = harness.time_batch(lambda: submit().result(), 100)
    farm.client.gather([submit() for _ in range(50)])
    t0 = time.perf_counter()
    farm.client.gather([submit() for _ in range(count)])
    return round_trip, count / (time.perf_counter() - t0)


def host_profile(p, b, device):
    """Wall time [s] of one batch of ``b`` in this process under cProfile and the cumulative
    shares of it of the functions of ``PROFILED``."""
    batch = [(i, *p.variants[i]) for i in range(b)]
    run_batch(batch, p.out_dir / "warm", device, False)
    prof = cProfile.Profile()
    prof.runcall(run_batch, batch, p.out_dir / "profiled", device, False)
    stats = pstats.Stats(prof).stats
    total = max(ct for (_, _, name), (_, _, _, ct, _) in stats.items() if name == "run_batch")
    return total, {label: sum(ct for (f, _, n), (_, _, _, ct, _) in stats.items()
                              if n == name and f.endswith(fn)) / total
                   for label, (fn, name) in PROFILED.items()}


def task_time(farm, p, b, device, repeats):
    """The best of ``repeats`` client wall times [s] of a batch_task of the first ``b`` variants
    of ``p`` (after one that warms the worker up), and its own ``seconds`` in that one."""
    payload, runs = [(i, *p.variants[i]) for i in range(b)], []
    for r in range(repeats + 1):
        out, t0 = p.out_dir / f"b{b}_{r}", time.perf_counter()
        got = farm.client.submit(batch_task, payload, str(out), device, False,
                                 pure=False).result()
        if r:
            runs.append((time.perf_counter() - t0, got["seconds"]))
        assert "error" not in got and len(got["rows"]) == b, got.get("error")
        assert all(r["status"] == "done" for r in got["rows"]), got["rows"][0]["reason"]
        shutil.rmtree(out)
    return min(runs)


def folder_kb(path):
    return sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file()) / 1e3


def client_costs(a, tmp, device):
    """0. what one variant costs the client and the disk: expansion (parse, mesh, checks),
    its pickled (index, scene, overrides) in a task, and its folder (series only; with USD)."""
    t0 = time.perf_counter()
    p = plan(a, tmp / "costs", a.variants, batch=a.variants)
    expand = (time.perf_counter() - t0) / a.variants
    pickled = len(cloudpickle.dumps([(i, *v) for i, v in enumerate(p.variants)])) / a.variants
    run_local(p, device)
    series_only = folder_kb(p.folder(0))
    p.usd, p.out_dir, p.variants = True, tmp / "costs_usd", p.variants[:1]
    run_local(p, device)
    print(f"\n0. per variant, on the client: expansion {expand * 1e3:.2f} ms, {pickled / 1e3:.1f} "
          f"kB pickled in its task; on disk: {series_only:.1f} kB (series.csv, run.json, "
          f"result.json), {folder_kb(p.folder(0)):.1f} kB with its USD stage")


def main():
    ap = harness.parser(__doc__, csv_file="cluster_scaling")
    for flag, default in OPTIONS.items():
        ap.add_argument(flag, type=type(default), default=default)
    a = ap.parse_args()
    logging.getLogger("distributed").setLevel(logging.ERROR)
    cuda = a.device.startswith("cuda")
    kind = "cuda" if cuda else "cpu"
    dev = harness.init_device("cuda:0" if cuda else "cpu")
    tmp = Path(tempfile.mkdtemp(prefix="cluster_scaling_"))
    p = plan(a, tmp / "plan", a.variants)
    scene = p.variants[0][0]
    work = scene.mesh.triangle_count * scene.time.steps  # triangle-steps of one variant
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{kind} ({dev.name}; {(h := harness.header(dev))['cores']} cores, {h['cpu']}), "
          f"{a.variants} variants of {a.cells} cells ({scene.mesh.triangle_count} triangles), "
          f"{scene.time.steps} steps: {work:.3g} triangle-steps each, series.csv only")
    client_costs(a, tmp, str(dev))
    rows = []

    def row(part, workers, batch, n, seconds, note=""):
        rows.append(dict(part=part, device=f"{kind}:{dev.name}", workers=workers, batch=batch,
                         variants=n, seconds=seconds, variants_per_second=n / seconds,
                         triangle_steps_per_second=n * work / seconds, note=note))

    sizes = [int(s) for s in a.batch_sizes.split(",")]
    big, per = max(sizes), {}  # per[every, b]: (t(b) - c0) / b [s]
    frames = {every: scene.time.steps // every + 1 for every in (10, 50)}  # a frame every 10, 50
    with connect(workers=1, cuda=cuda) as farm:
        rt, rate = dask_costs(farm)
        row("round_trip", 1, 0, 1, rt, "no-op task, one at a time")
        row("throughput", 1, 0, 1000, 1000 / rate, "1000 no-op tasks submitted at once")
        print(f"\n1. round trip of a no-op task (1 worker): {rt * 1e3:.2f} ms; 1000 submitted "
              f"at once: {rate:.0f} tasks/s")
        c0, _ = task_time(farm, plan(a, tmp / "one_step", 1, 5e-4, every=1), 1, kind, a.repeats)
        row("fixed", 1, 1, 1, c0, "a task of one variant, one step")
        print(f"\n2. fixed cost of a task: one variant of one step: c0 = {c0 * 1e3:.1f} ms "
              f"(round trip, stacking, graph capture, files)")
        for every, n in frames.items():
            q = plan(a, tmp / f"plan{every}", big, every=every)
            print(f"\n   one batch_task at a time on 1 worker, {n} frames a variant "
                  f"(best of {a.repeats})\n{TASKS.header()}")
            for b in sizes:
                seconds, inside = task_time(farm, q, b, kind, a.repeats)
                per[every, b] = (seconds - c0) / b
                row("task", 1, b, b, seconds, f"{n} frames; in task {inside:.6g} s")
                print(TASKS.row(b, seconds, inside, per[every, b]))
    c1 = per[10, big]
    per_frame = (c1 - per[50, big]) / (frames[10] - frames[50])
    stepping = c1 - frames[10] * per_frame
    bmin = 19 * c0 / c1
    print(f"\n   c1 = {c1 * 1e3:.2f} ms per variant at b = {big} with {frames[10]} frames, of "
          f"which {per_frame * 1e3:.3f} ms per frame (host: diagnostics, checks, its series "
          f"row) and {stepping * 1e3:.2f} ms the rest ({work / max(stepping, 1e-12):.3g} "
          f"triangle-steps/s)\n   c0 < 5 % of a task when c1 b >= 19 c0: b >= {bmin:.1f} "
          f"variants here, a task of >= {19 * c0:.2f} s")
    row("fit", 1, big, 0, float("nan"), f"c0={c0:.6g} s, c1={c1:.6g} s/variant, "
        f"per_frame={per_frame:.6g} s, rest={stepping:.6g} s, b_min={bmin:.4g}, "
        f"min_task={19 * c0:.4g} s")

    print(f"\n3. {a.variants} variants in batches of {a.batch} (best of {a.repeats}; the "
          f"auto batch size of this sweep would be {auto_batch_size(p, 1, cuda)} on one slot)\n"
          + SCALING.header())
    counts = [int(s) for s in a.workers.split(",")]
    farms = {w: connect(workers=w, cuda=cuda) for w in counts}  # all started, idle until used
    for w, farm in farms.items():
        run_on_cluster(plan(a, tmp / f"warm{w}", 2 * w, 0.01, 1), farm, kind)
    times = {w: [] for w in [0, *farms]}  # 0: in this process, no Dask
    for r in range(a.repeats):  # the configurations take turns: each sees the same load
        for w, ts in times.items():
            t0 = time.perf_counter()
            q = plan(a, tmp / f"run{w}_{r}", a.variants, batch=a.batch)
            result = run_on_cluster(q, farms[w], kind) if w else run_local(q, dev)
            ts.append(time.perf_counter() - t0)
            assert result.count("done") == a.variants, [f["reason"] for f in result.failures]
            shutil.rmtree(q.out_dir)
    for farm in reversed(list(farms.values())):  # last in, first out: log levels restored
        farm.close()
    for w, ts in times.items():
        row("scaling", w, a.batch, a.variants, min(ts),
            "in this process, no Dask" if w == 0 else f"median {np.median(ts):.4g} s")
        print(SCALING.row(w or "no Dask", min(ts), rows[-1]["variants_per_second"],
                          rows[-1]["triangle_steps_per_second"],
                          f"{min(times[counts[0]]) / min(ts):.2f}x" if w else ""))
    total, shares = host_profile(plan(a, tmp / "profile", 16), 16, dev)
    print(f"\n4. one batch of 16 in this process under cProfile: {total:.3f} s; cumulative "
          f"shares (a call includes what it calls): "
          + ", ".join(f"{k} {v:.0%}" for k, v in shares.items()))
    row("profile", 0, 16, 16, total, "; ".join(f"{k}={v:.3f}" for k, v in shares.items()))
    shutil.rmtree(tmp)
    print(f"\nwrote {harness.write_csv(harness.csv_path(a, dev), rows, device=dev)}")


if __name__ == "__main__":
    main()
