"""Aggregate triangle-steps/s of K variants batched (``warp-fvm sweep``) against one by one.

    python benchmarks/sweep_rate.py [--device cpu|cuda] [--sizes 14x4,50x12] [--ks 1,4,16,64]
        [--steps 200] [--repeats 3] [--precision float32] [--csv out/sweep_rate.csv]

Each (size, K): K variants of a clamped beam under gravity with Young's moduli spread over
1e5..2e5 Pa (no outputs). Batched: one ``stacked_simulation`` of the K stacked meshes, --steps
steps replayed as one graph. One by one: K ``Simulation``s, each stepping --steps (its own
graph), in turn. Warm-up (compile, capture) excluded; median of --repeats. Rate = K × triangles
× steps / wall time. Prints a table and writes CSV.
"""

import argparse
import csv
import statistics
import time
from pathlib import Path

import numpy as np
import warp as wp

from warp_fvm import Simulation, load_scene
from warp_fvm.sim.sweep import stacked_simulation
from warp_fvm import quiet as quiet_warp


def scenes(nx, ny, k, precision):
    return [load_scene("cantilever_gravity", [f"mesh.cells=[{nx},{ny}]",
                                              f'precision="{precision}"', "time.dt=1e-5",
                                              "time.duration=1000", f"material.young={e}"])
            for e in np.linspace(1e5, 2e5, k)]


def timed(sims, device, steps, repeats):
    for s in sims:
        s.step(steps)  # warm-up: compile, capture
    wp.synchronize_device(device)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for s in sims:
            s.step(steps)
        wp.synchronize_device(device)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--sizes", default="14x4,50x12")
    p.add_argument("--ks", default="1,4,16,64")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--precision", default="float32")
    p.add_argument("--csv", type=Path, default=Path("out/sweep_rate.csv"))
    a = p.parse_args()
    quiet_warp()
    wp.init()
    device = wp.get_device(a.device)
    rows = []
    print(f"device {device} ({device.name}), {a.precision}, {a.steps} steps per timing")
    print(f"{'cells':>7} {'K':>4} {'triangles':>10} {'batched tri-steps/s':>20} "
          f"{'one-by-one':>12} {'speed-up':>9}")
    for size in a.sizes.split(","):
        nx, ny = (int(s) for s in size.split("x"))
        for k in (int(s) for s in a.ks.split(",")):
            variants = scenes(nx, ny, k, a.precision)
            tris = sum(s.mesh.triangle_count for s in variants)
            work = tris * a.steps
            batched = work / timed([stacked_simulation(variants, device)], device, a.steps,
                                   a.repeats)
            single = work / timed([Simulation(s, device) for s in variants], device, a.steps,
                                  a.repeats)
            rows.append(dict(device=str(device), name=device.name, precision=a.precision,
                             cells=size, variants=k, triangles=tris, steps=a.steps,
                             batched_triangle_steps_per_second=batched,
                             one_by_one_triangle_steps_per_second=single,
                             speedup=batched / single))
            print(f"{size:>7} {k:>4} {tris:>10} {batched:>20.3g} {single:>12.3g} "
                  f"{batched / single:>8.2f}x", flush=True)
    a.csv.parent.mkdir(parents=True, exist_ok=True)
    with open(a.csv, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {a.csv}")


if __name__ == "__main__":
    main()
