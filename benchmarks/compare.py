"""The "same run" table: warp_fvm against its peers, same mesh, same dt, same number of steps.

    python benchmarks/compare.py [--device cpu] [--sizes 14x4,50x12,100x25,200x50,400x250]
        [--precision float32] [--dt 1e-5] [--steps N] [--repeats 5] [--min-seconds 0]
        [--peers numpy,newton]
        [--newton-python .venv-newton/bin/python] [--copy-mib 256]
        [--csv out/compare.csv] [--png out/compare.png]

For each rectangle mesh (the clamped beam of the benchmarks: gravity, left side fixed) it times

* ``ours``: ``warp_fvm.Simulation`` on ``--device``, a batch of steps replayed from one graph;
* ``numpy``: ``benchmarks/numpy_baseline.py``, the same scheme in numpy (always the host CPU);
* ``newton``: ``benchmarks/newton_peer.py``, Newton's ``SolverSemiImplicit`` on the same mesh
  (float32; another membrane law, so speed only). Imported here if ``newton`` is importable,
  else run as a subprocess under ``--newton-python``, else skipped;
* ``floor``: the fewest bytes a step must move over the device's measured copy bandwidth.

Each batch is ``steps`` steps (by default 4e6 / triangles, clamped to [20, 2000], even), the same
for every implementation; warm-up (compiling, capturing, one batch) is excluded and the median of
``--repeats`` batches (more until ``--min-seconds`` have passed) is reported. The implementations
in this process take turns batch by batch (``common.time_batches``), so that bursts of machine
noise hit them alike; Newton under ``--newton-python`` is timed apart
(its mode ends in "/subproc"). ``ours/this`` is ours' steps/s over that row's; on the floor row
it is the fraction of the bandwidth floor that ours reaches.

Bandwidth: the median time of ``wp.copy`` between two arrays of ``--copy-mib`` MiB; a copy
reads and writes every byte, so bandwidth = 2 · size / time [B/s].

Floor count, per step, with s the scalar size (4 B in float32) and indices int32: every vertex
reads x and v and writes them back (8 s) and reads 1/M (s); every triangle reads its 3 indices
(12 B) and its rest data, D0⁻¹ and A_e (5 s; the corner vectors g_j, g_k = −A_e · rows of D0⁻¹
follow from them). So bytes ≥ 9 s · V + (12 + 5 s) · T, about 50 B per triangle in float32 (V ≈
T/2). Gravity and the Lamé constants are negligible; a force accumulator is not counted (a fused
gather kernel keeps forces in registers). Ours today stores g_j, g_k as well (12 + 8 s per
triangle) and, with two kernels, also moves the force accumulator f (scattered atomically, then
read and cleared: ≥ 6 s per vertex beyond the floor). On a CPU whose caches hold the whole working
set, a step can beat this DRAM floor.
"""

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import warp as wp

import common
import numpy_baseline
from warp_fvm import Simulation

HERE = Path(__file__).resolve().parent


def default_steps(triangles):
    """Steps per timed batch: about 4e6 triangle-steps, in [20, 2000], even."""
    n = int(min(2000, max(20, round(4e6 / triangles))))
    return n + n % 2


def ours_batch(scene, device, steps):
    """(batch, sim): warp_fvm replaying one graph of ``steps`` steps (compiled on first call)."""
    sim = Simulation(scene, device)
    return common.synced(lambda: sim.step(steps), device), sim


def numpy_batch(scene, steps):
    """A batch of ``steps`` steps of the numpy peer."""
    sim = numpy_baseline.NumpyFVM(scene)
    return lambda: sim.step(steps)


def newton_peer_module():
    try:
        import newton_peer  # needs newton in this interpreter
        return newton_peer
    except ImportError:
        return None


def newton_batch(newton_peer, scene, device, steps):
    """(batch, mode) of the Newton peer in this process."""
    beam = newton_peer.NewtonBeam(scene, device)
    return common.synced(lambda: beam.step(steps), device), beam.mode


def newton_subprocess(python, device, size, steps, repeats, dt, min_seconds):
    """(seconds per step, mode) of benchmarks/newton_peer.py run under another ``python``."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "newton.json"
        path = [str(HERE.parent)] + [p for p in [os.environ.get("PYTHONPATH")] if p]
        subprocess.run([python, str(HERE / "newton_peer.py"), "--device", str(device), "--sizes",
                        size, "--steps", str(steps), "--repeats", str(repeats), "--dt", repr(dt),
                        "--min-seconds", repr(min_seconds), "--json", str(out)],
                       env=dict(os.environ, PYTHONPATH=os.pathsep.join(path)), check=True,
                       stdout=subprocess.DEVNULL)
        row = json.loads(out.read_text())[0]
    return row["seconds_per_step"], row["mode"]


def copy_bandwidth(device, mib, repeats=10):
    """Device copy bandwidth [B/s]: bytes read + written by ``wp.copy``, median of repeats."""
    src = wp.ones(mib * 2**20 // 4, dtype=wp.float32, device=device)
    dst = wp.empty_like(src)
    return 2 * src.capacity / common.time_batch(common.synced(lambda: wp.copy(dst, src), device),
                                                repeats)


def floor_bytes(vertices, triangles, scalar_bytes):
    """Fewest bytes a step must move (module docstring): 9 s V + (12 + 5 s) T."""
    return 9 * scalar_bytes * vertices + (12 + 5 * scalar_bytes) * triangles


def plot(rows, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    for impl in dict.fromkeys(r["impl"] for r in rows):
        pts = sorted((r["triangles"], r["seconds_per_step"]) for r in rows if r["impl"] == impl)
        ax.loglog(*zip(*pts), "--" if impl == "floor" else "o-", label=impl)
    ax.set_xlabel("triangles")
    ax.set_ylabel("wall time per step [s]")
    ax.set_title(title, fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


TABLE = common.Table(("cells", 9, ""), ("triangles", 9, ""), ("steps", 5, ""), ("impl", 7, ""),
                     ("mode", 13, ""), ("us/step", 11, ".2f"), ("steps/s", 11, ",.0f"),
                     ("tri-steps/s", 11, ".3g"), ("ours/this", 9, ".2f"))


def main():
    p = common.parser(__doc__, csv_file="compare.csv")
    common.add_timing(p, "14x4,50x12,100x25,200x50,400x250", steps=None)
    p.add_argument("--precision", default="float32", choices=["float32", "float64"])
    p.add_argument("--dt", type=float, default=1e-5)
    p.add_argument("--peers", default="numpy,newton")
    p.add_argument("--newton-python", help="python with newton, used if this one lacks it")
    p.add_argument("--copy-mib", type=int, default=256)
    p.add_argument("--png", type=Path, default=Path("out/compare.png"))
    a = p.parse_args()
    device = common.init_device(a.device)
    peers = a.peers.split(",") if a.peers else []
    newton_peer = newton_peer_module() if "newton" in peers else None
    if "newton" in peers and newton_peer is None and not a.newton_python:
        print("newton: not importable and no --newton-python: skipped")
    bandwidth = copy_bandwidth(device, a.copy_mib)
    scalar_bytes = 4 if a.precision == "float32" else 8
    title = f"{common.describe(device)}, {a.precision}, dt = {a.dt:g} s"
    print(title)
    print(f"copy bandwidth {bandwidth / 1e9:.1f} GB/s (wp.copy of {a.copy_mib} MiB, median)")
    print(TABLE.header())
    rows = []
    for size, nx, ny in a.sizes:
        scene = common.benchmark_scene(nx, ny, a.precision, a.dt)
        tris, verts = scene.mesh.triangle_count, scene.mesh.vertex_count
        steps = a.steps + a.steps % 2 if a.steps else default_steps(tris)
        batches, modes = {}, {"ours": "graph", "numpy": "host cpu"}
        batches["ours"], sim = ours_batch(scene, device, steps)
        if "numpy" in peers:
            batches["numpy"] = numpy_batch(scene, steps)
        if newton_peer is not None:
            batches["newton"], modes["newton"] = newton_batch(newton_peer, scene, device, steps)
        times = common.time_batches(batches, a.repeats, min_seconds=a.min_seconds)
        seconds = {k: t / steps for k, t in times.items()}
        if newton_peer is None and "newton" in peers and a.newton_python:
            seconds["newton"], modes["newton"] = newton_subprocess(
                a.newton_python, device, size, steps, a.repeats, a.dt, a.min_seconds)
            modes["newton"] += "/subproc"
        seconds["floor"], modes["floor"] = floor_bytes(verts, tris, scalar_bytes) / bandwidth, \
            "bandwidth"
        if not np.isfinite(sim.positions()).all():
            print(f"warning: {size}: ours ends in a non-finite state (dt too large?)")
        ours_s = seconds["ours"]
        for impl, per_step in seconds.items():
            rows.append(dict(**common.device_fields(device), precision=a.precision, dt=a.dt,
                             cells=size, triangles=tris, steps=steps, impl=impl,
                             mode=modes[impl], **common.rate_fields(per_step, tris),
                             ours_over_this=per_step / ours_s,
                             copy_bandwidth_bytes_per_second=bandwidth))
            print(TABLE.row(size, tris, steps, impl, modes[impl],
                            *common.rate_cells(per_step, tris), per_step / ours_s))
    print(f"wrote {common.write_csv(a.csv, rows)}")
    try:
        plot(rows, a.png, title)
        print(f"wrote {a.png}")
    except ImportError:
        print("matplotlib not importable: no PNG", file=sys.stderr)


if __name__ == "__main__":
    main()
