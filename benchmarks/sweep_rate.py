"""Aggregate triangle-steps/s of K variants batched (``warp-fvm sweep``) against one by one.

    python benchmarks/sweep_rate.py [--device cpu|cuda] [--sizes 14x4,50x12] [--ks 1,4,16,64]
        [--steps 200] [--repeats 3] [--min-seconds 0] [--precision float32]
        [--csv out/sweep_rate.csv]

Each (size, K): K variants of a clamped beam under gravity with Young's moduli spread over
1e5..2e5 Pa (no outputs). Batched: one ``stacked_simulation`` of the K stacked meshes, --steps
steps replayed as one graph. One by one: K ``Simulation``s, each stepping --steps (its own
graph), in turn. Warm-up (compile, capture) excluded; median of --repeats. Rate = K × triangles
× steps / wall time. Prints a table and writes CSV.
"""

import numpy as np

import common
from warp_fvm import Simulation
from warp_fvm.sim.sweep import stacked_simulation

TABLE = common.Table(("cells", 7, ""), ("K", 4, ""), ("triangles", 10, ""),
                     ("batched tri-steps/s", 20, ".3g"), ("one-by-one", 12, ".3g"),
                     ("speed-up", 9, ""))


def scenes(nx, ny, k, precision):
    """K benchmark beams on nx × ny cells, E from 1e5 to 2e5 Pa."""
    return [common.benchmark_scene(nx, ny, precision, 1e-5, f"material.young={e}")
            for e in np.linspace(1e5, 2e5, k)]


def timed(sims, device, steps, repeats, min_seconds):
    """Wall time [s] of ``steps`` steps of every simulation in ``sims``, one after the other."""
    def step_all():
        for s in sims:
            s.step(steps)
    return common.time_batch(common.synced(step_all, device), repeats, min_seconds=min_seconds)


def main():
    p = common.parser(__doc__, csv_file="sweep_rate.csv")
    common.add_timing(p, "14x4,50x12", repeats=3)
    p.add_argument("--ks", default="1,4,16,64")
    p.add_argument("--precision", default="float32")
    p.add_argument("--stepping", default="auto", choices=("auto", "resident", "launches"),
                   help="stepping of the batched and the one-by-one runs (default: auto)")
    a = p.parse_args()
    device = common.init_device(a.device)
    rows = []
    print(f"device {common.describe(device)}, {a.precision}, {a.steps} steps per timing")
    print(TABLE.header())
    for size, nx, ny in a.sizes:
        for k in (int(s) for s in a.ks.split(",")):
            variants = scenes(nx, ny, k, a.precision)
            tris = sum(s.mesh.triangle_count for s in variants)
            work = tris * a.steps
            timing = (device, a.steps, a.repeats, a.min_seconds)
            batched = work / timed([stacked_simulation(variants, device, stepping=a.stepping)],
                                   *timing)
            single = work / timed([Simulation(s, device, stepping=a.stepping)
                                   for s in variants], *timing)
            rows.append(dict(**common.device_fields(device), precision=a.precision,
                             stepping=a.stepping, cells=size, variants=k, triangles=tris, steps=a.steps,
                             batched_triangle_steps_per_second=batched,
                             one_by_one_triangle_steps_per_second=single,
                             speedup=batched / single))
            print(TABLE.row(size, k, tris, batched, single, f"{batched / single:.2f}x"),
                  flush=True)
    print(f"wrote {common.write_csv(a.csv, rows)}")


if __name__ == "__main__":
    main()
