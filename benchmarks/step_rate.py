"""Steps/s of the explicit StVK step: the benchmark beam (no outputs) on rectangle meshes, in
batches of --steps replayed as a graph per --stepping, warm-up excluded, median of --repeats.
"""

import harness
from warp_fvm import Simulation

TABLE = harness.rate_table()


def measure(device, nx, ny, steps, repeats, precision="float32", assembly="atomic",
            min_seconds=0.0, stepping="auto") -> dict:
    """The CSV row of the benchmark beam on nx × ny cells (ValueError: resident does not fit)."""
    sim = Simulation(harness.benchmark_scene(nx, ny, precision), device, assembly=assembly,
                     stepping=stepping)
    batch, tris = harness.synced(lambda: sim.step(steps), device), sim.model.triangle_count
    per_step = harness.time_batch(batch, repeats, min_seconds=min_seconds) / steps
    return dict(**harness.device_fields(device), precision=precision, assembly=assembly,
                stepping=stepping, cells=f"{nx}x{ny}", triangles=tris,
                **harness.rate_fields(per_step, tris))


def line(r: dict) -> str:
    return f"{r['stepping']:9s} " + TABLE.row(r["cells"], r["triangles"], *harness.rate_cells(
        r["seconds_per_step"], r["triangles"]))


def main():
    p = harness.parser(__doc__, csv_file="step_rate", sizes="14x4,50x12,100x25,200x50")
    p.add_argument("--precision", default="float32")
    p.add_argument("--assembly", default="atomic", choices=("atomic", "gather"))
    p.add_argument("--stepping", default="auto", help="comma-separated: auto, resident, launches")
    a = p.parse_args()
    device = harness.init_device(a.device)

    def rows_of(size, nx, ny):
        rows = []
        for stepping in a.stepping.split(","):
            try:
                rows.append(measure(device, nx, ny, a.steps, a.repeats, a.precision, a.assembly,
                                    a.min_seconds, stepping))
            except ValueError as exc:  # resident where the mesh does not fit
                print(f"{stepping:9s} {size}: {exc}")
        return rows

    harness.table_run(a, device, f"device {harness.describe(device)}, {a.precision}, "
                      f"{a.assembly} assembly", "stepping  " + TABLE.header(), rows_of, line)


if __name__ == "__main__":
    main()
