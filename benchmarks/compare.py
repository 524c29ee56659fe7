"""The "same run" table (docs/performance.md#same-run-ours-against-numpy-and-newton): warp_fvm
against its peers on the benchmark beam, same mesh, dt and step count, taking turns.

Rows: ``ours`` (``Simulation``, one graph), ``numpy`` (``numpy_baseline``, host CPU), ``newton``
(``newton_peer``, where importable) and ``floor``: the fewest bytes a step must move, 9 s·V +
(12 + 5 s)·T for scalar size s [B] (x, v read and written, 1/M read per vertex; 3 int32 indices,
D0⁻¹ and A_e per triangle; mixed: s = 8 for vertex data, 4 for triangle data), over the
``wp.copy`` bandwidth 2·size/time [B/s]. ``ours/this``: ours' steps/s over the row's (floor: the
share of the floor ours reaches).
"""

import contextlib
import functools
from pathlib import Path

import numpy as np
import warp as wp

import harness
import numpy_baseline
from warp_fvm import Simulation

SCALAR_BYTES = {"float32": (4, 4), "mixed": (8, 4), "float64": (8, 8)}  # (state, compute)
TABLE = harness.Table(("cells", 9, ""), ("triangles", 9, ""), ("steps", 5, ""), ("impl", 7, ""),
                      ("mode", 13, ""), ("us/step", 11, ".2f"), ("steps/s", 11, ",.0f"),
                      ("tri-steps/s", 11, ".3g"), ("ours/this", 9, ".2f"))


def default_steps(triangles):
    """Steps per timed batch: about 4e6 triangle-steps, in [20, 2000], even."""
    n = int(min(2000, max(20, round(4e6 / triangles))))
    return n + n % 2


def newton_peer_module():
    """The newton_peer module, or None where ``newton`` is not importable."""
    with contextlib.suppress(ImportError):
        import newton_peer
        return newton_peer
    return None


def copy_bandwidth(device, mib, repeats=10):
    """Device copy bandwidth [B/s]: bytes read + written by ``wp.copy``, median of repeats."""
    src = wp.ones(mib * 2**20 // 4, dtype=wp.float32, device=device)
    dst = wp.empty_like(src)
    copy = harness.synced(lambda: wp.copy(dst, src), device)
    return 2 * src.capacity / harness.time_batch(copy, repeats)


def measure(device, nx, ny, *, precision="float32", dt=1e-5, steps=None, repeats=5,
            min_seconds=0.0, peers=(), newton=None, bandwidth) -> list[dict]:
    """The CSV rows (ours, peers, floor) of nx × ny cells; ``newton``: newton_peer or None."""
    scene = harness.benchmark_scene(nx, ny, precision, dt)
    tris, verts = scene.mesh.triangle_count, scene.mesh.vertex_count
    steps = steps + steps % 2 if steps else default_steps(tris)
    sim = Simulation(scene, device)
    batches = {"ours": harness.synced(lambda: sim.step(steps), device)}
    resident = getattr(sim.solver, "resident", False)  # what stepping="auto" chose
    modes = {"ours": "resident" if resident else "graph", "numpy": "host cpu",
             "floor": "bandwidth"}
    if "numpy" in peers:
        batches["numpy"] = functools.partial(numpy_baseline.NumpyFVM(scene).step, steps)
    if "newton" in peers and newton is not None:
        beam = newton.NewtonBeam(scene, device)
        batches["newton"] = harness.synced(lambda: beam.step(steps), device)
    seconds = {k: t / steps for k, t in harness.time_batches(batches, repeats,
                                                             min_seconds=min_seconds).items()}
    if "newton" in batches:
        modes["newton"] = beam.mode  # after the warm-up: "launches" where capture failed
    state, compute = SCALAR_BYTES[precision]  # the floor (module docstring)
    seconds["floor"] = (9 * state * verts + (12 + 5 * compute) * tris) / bandwidth
    if not np.isfinite(sim.positions()).all():
        print(f"warning: {nx}x{ny}: ours ends in a non-finite state (dt too large?)")
    return [dict(**harness.device_fields(device), precision=precision, dt=dt, cells=f"{nx}x{ny}",
                 triangles=tris, steps=steps, impl=impl, mode=modes[impl],
                 **harness.rate_fields(per_step, tris), ours_over_this=per_step / seconds["ours"],
                 copy_bandwidth_bytes_per_second=bandwidth) for impl, per_step in seconds.items()]


def line(r: dict) -> str:
    return TABLE.row(r["cells"], r["triangles"], r["steps"], r["impl"], r["mode"],
                     *harness.rate_cells(r["seconds_per_step"], r["triangles"]),
                     r["ours_over_this"])


def main():
    p = harness.parser(__doc__, csv_file="compare", sizes="14x4,50x12,100x25,200x50,400x250",
                       steps=None)
    p.add_argument("--precision", default="float32", choices=list(SCALAR_BYTES))
    p.add_argument("--dt", type=float, default=1e-5)
    p.add_argument("--peers", default="numpy,newton")
    p.add_argument("--copy-mib", type=int, default=256)
    p.add_argument("--png", type=Path, help="chart (default: beside the CSV)")
    a = p.parse_args()
    device = harness.init_device(a.device)
    peers = a.peers.split(",") if a.peers else []
    newton = newton_peer_module() if "newton" in peers else None
    if "newton" in peers and newton is None:
        print("newton: not importable: skipped")
    bandwidth = copy_bandwidth(device, a.copy_mib)
    title = f"{harness.describe(device)}, {a.precision}, dt = {a.dt:g} s"
    rows = harness.table_run(a, device, f"{title}\ncopy bandwidth {bandwidth / 1e9:.1f} GB/s "
                             f"(wp.copy of {a.copy_mib} MiB, median)", TABLE.header(),
                             lambda size, nx, ny: measure(
                                 device, nx, ny, precision=a.precision, dt=a.dt, steps=a.steps,
                                 repeats=a.repeats, min_seconds=a.min_seconds, peers=peers,
                                 newton=newton, bandwidth=bandwidth), line)
    fig, ax = harness.figure(figsize=(6.4, 4.8))
    for impl in dict.fromkeys(r["impl"] for r in rows):
        pts = sorted((r["triangles"], r["seconds_per_step"]) for r in rows if r["impl"] == impl)
        ax.loglog(*zip(*pts), "--" if impl == "floor" else "o-", label=impl)
    ax.set(xlabel="triangles", ylabel="wall time per step [s]")
    ax.set_title(title, fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    print(f"wrote {harness.save(fig, a.png or harness.csv_path(a, device).with_suffix('.png'))}")


if __name__ == "__main__":
    main()
