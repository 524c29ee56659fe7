"""Steps/s of the explicit StVK step on rectangle meshes, per device.

    python benchmarks/step_rate.py [--device cpu] [--sizes 14x4,100x25,200x50] [--steps 200]
        [--repeats 5] [--precision float32] [--assembly atomic|gather] [--csv out/step_rate.csv]

Each size: a clamped beam with gravity (no outputs), steps replayed in batches of --steps (as a
graph on CUDA), warm-up excluded, the median of --repeats batches. Prints a table and writes CSV.
"""

import argparse
import csv
import statistics
import time
from pathlib import Path

import warp as wp

from warp_fvm import Simulation, load_scene
from warp_fvm import quiet as quiet_warp


def measure(device, nx, ny, steps, repeats, precision, assembly="atomic"):
    scene = load_scene("cantilever_gravity", [f"mesh.cells=[{nx},{ny}]", f'precision="{precision}"',
                                              "time.dt=1e-5", "time.duration=1000"])
    sim = Simulation(scene, device, assembly=assembly)
    sim.step(steps)  # warm-up: compiles, captures the graph
    wp.synchronize_device(device)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        sim.step(steps)
        wp.synchronize_device(device)
        times.append(time.perf_counter() - t0)
    per_step = statistics.median(times) / steps
    return sim.model.triangle_count, per_step


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--sizes", default="14x4,50x12,100x25,200x50")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--precision", default="float32")
    p.add_argument("--assembly", default="atomic", choices=("atomic", "gather"))
    p.add_argument("--csv", type=Path, default=Path("out/step_rate.csv"))
    a = p.parse_args()
    quiet_warp()
    wp.init()
    device = wp.get_device(a.device)
    rows = []
    print(f"device {device} ({device.name}), {a.precision}, {a.assembly} assembly")
    print(f"{'cells':>10} {'triangles':>10} {'us/step':>10} {'steps/s':>12} {'tri-steps/s':>12}")
    for size in a.sizes.split(","):
        nx, ny = (int(s) for s in size.split("x"))
        tris, per_step = measure(device, nx, ny, a.steps, a.repeats, a.precision, a.assembly)
        rows.append(dict(device=str(device), name=device.name, precision=a.precision,
                         assembly=a.assembly, cells=size,
                         triangles=tris, seconds_per_step=per_step, steps_per_second=1 / per_step,
                         triangle_steps_per_second=tris / per_step))
        print(f"{size:>10} {tris:>10} {per_step * 1e6:>10.2f} {1 / per_step:>12,.0f} "
              f"{tris / per_step:>12.3g}")
    a.csv.parent.mkdir(parents=True, exist_ok=True)
    with open(a.csv, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {a.csv}")


if __name__ == "__main__":
    main()
