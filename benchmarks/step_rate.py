"""Steps/s of the explicit StVK step on rectangle meshes, per device.

    python benchmarks/step_rate.py [--device cpu] [--sizes 14x4,100x25,200x50] [--steps 200]
        [--repeats 5] [--min-seconds 0] [--precision float32] [--assembly atomic|gather]
        [--stepping launches,resident] [--csv out/step_rate.csv]

Each size: a clamped beam with gravity (no outputs), steps replayed in batches of --steps (as a
graph), warm-up excluded, the median of --repeats batches (``common.time_batches``). Prints a
table and writes CSV.
"""

import common
from warp_fvm import Simulation

TABLE = common.rate_table()


def measure(device, nx, ny, steps, repeats, precision, assembly="atomic", min_seconds=0.0,
            stepping="auto"):
    """(triangles, wall time per step [s]) of the benchmark beam on nx × ny cells."""
    sim = Simulation(common.benchmark_scene(nx, ny, precision), device, assembly=assembly,
                     stepping=stepping)
    batch = common.synced(lambda: sim.step(steps), device)
    per_step = common.time_batch(batch, repeats, min_seconds=min_seconds) / steps
    return sim.model.triangle_count, per_step


def main():
    p = common.parser(__doc__, csv_file="step_rate.csv")
    common.add_timing(p, "14x4,50x12,100x25,200x50")
    p.add_argument("--precision", default="float32")
    p.add_argument("--assembly", default="atomic", choices=("atomic", "gather"))
    p.add_argument("--stepping", default="auto",
                   help="comma-separated: auto, resident, launches (each size is measured "
                        "with each; resident where the mesh fits)")
    a = p.parse_args()
    device = common.init_device(a.device)
    rows = []
    print(f"device {common.describe(device)}, {a.precision}, {a.assembly} assembly")
    print("stepping  " + TABLE.header())
    for size, nx, ny in a.sizes:
        for stepping in a.stepping.split(","):
            try:
                tris, per_step = measure(device, nx, ny, a.steps, a.repeats, a.precision,
                                         a.assembly, a.min_seconds, stepping)
            except ValueError as exc:  # resident where the mesh does not fit
                print(f"{stepping:9s} {size}: {exc}")
                continue
            rows.append(dict(**common.device_fields(device), precision=a.precision,
                             assembly=a.assembly, stepping=stepping, cells=size,
                             triangles=tris, **common.rate_fields(per_step, tris)))
            print(f"{stepping:9s} " + TABLE.row(size, tris, *common.rate_cells(per_step, tris)),
                  flush=True)
    print(f"wrote {common.write_csv(a.csv, rows)}")


if __name__ == "__main__":
    main()
