"""Aggregate triangle-steps/s (K × triangles × steps / wall time) of K variants batched
(``warp-fvm sweep``) against one by one: K benchmark beams, Young's moduli 1e5..2e5 Pa, as one
``stacked_simulation`` and as K ``Simulation``s in turn, --steps each; median of --repeats.
"""

import numpy as np

import harness
from warp_fvm import Simulation
from warp_fvm.sim.sweep import stacked_simulation

TABLE = harness.Table(("cells", 7, ""), ("K", 4, ""), ("triangles", 10, ""),
                      ("batched tri-steps/s", 20, ".3g"), ("one-by-one", 12, ".3g"),
                      ("speed-up", 9, ""))


def measure(device, nx, ny, k, steps, repeats, precision="float32", stepping="auto",
            min_seconds=0.0, alone=True) -> dict:
    """The CSV row of K variants on nx × ny cells (``alone=False``: batched only, NaN else)."""
    variants = [harness.benchmark_scene(nx, ny, precision, 1e-5, f"material.young={e}")
                for e in np.linspace(1e5, 2e5, k)]
    tris = sum(s.mesh.triangle_count for s in variants)

    def rate(sims):
        step_all = harness.synced(lambda: [s.step(steps) for s in sims], device)
        return tris * steps / harness.time_batch(step_all, repeats, min_seconds=min_seconds)

    batched = rate([stacked_simulation(variants, device, stepping=stepping)])
    single = rate([Simulation(s, device, stepping=stepping) for s in variants]) if alone else np.nan
    return dict(**harness.device_fields(device), precision=precision, stepping=stepping,
                cells=f"{nx}x{ny}", variants=k, triangles=tris, steps=steps,
                batched_triangle_steps_per_second=batched,
                one_by_one_triangle_steps_per_second=single, speedup=batched / single)


def line(r: dict) -> str:
    return TABLE.row(r["cells"], r["variants"], r["triangles"],
                     r["batched_triangle_steps_per_second"],
                     r["one_by_one_triangle_steps_per_second"], f"{r['speedup']:.2f}x")


def main():
    p = harness.parser(__doc__, csv_file="sweep_rate", sizes="14x4,50x12", repeats=3)
    p.add_argument("--ks", default="1,4,16,64")
    p.add_argument("--precision", default="float32")
    p.add_argument("--stepping", default="auto", choices=("auto", "resident", "launches"))
    a = p.parse_args()
    device = harness.init_device(a.device)
    harness.table_run(a, device, f"device {harness.describe(device)}, {a.precision}, {a.steps} "
                      "steps per timing", TABLE.header(), lambda size, nx, ny: [
                          measure(device, nx, ny, int(k), a.steps, a.repeats, a.precision,
                                  a.stepping, a.min_seconds) for k in a.ks.split(",")], line)


if __name__ == "__main__":
    main()
