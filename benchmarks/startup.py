"""Start-up time against output_every: building a simulation and running its first output frame,
graph capture included, with capture in chunks of ``CAPTURE_CHUNK`` steps (``chunked``, the code
now) and, for comparison, one graph of the whole frame (``whole``, the code before).

Scene: ``cantilever_gravity`` 14×4 cells (112 triangles), float32, dt = 1e-5 s (the benchmark
beam, ``harness.benchmark_scene``), stepped by launches (graphs; ``auto`` would step this small
body block-resident on CUDA, which captures nothing). The kernels are compiled and loaded once
before any timing, so the times are those of a process whose kernels are in Warp's cache. Per
policy and output_every, each repeat builds a fresh ``Simulation`` (``build``), times its first
frame (``first``: capture and replay) and its second (``next``: replay only); ``capture`` = first
− next. Medians of the repeats ([s]); ``whole`` runs once at output_every ≥ 1000 (seconds per
call). ``captured`` counts the solver steps made from Python (``tests/test_capture.py``). Every
row names the device, Warp version, commit and date.
"""

import statistics
import sys
import time

import warp as wp

import harness
from warp_fvm import Simulation
from warp_fvm.sim import simulation

WHOLE = 10**9  # a chunk no frame reaches: one graph per frame, as before chunking


def measure(device, every: int, chunk: int) -> dict:
    """Times [s] of one fresh simulation: build, first frame, next frame; steps captured."""
    simulation.CAPTURE_CHUNK = chunk
    scene = harness.benchmark_scene(14, 4, "float32", 1e-5, f"time.output_every={every}")
    t0 = time.perf_counter()
    sim = Simulation(scene, device, stepping="launches")  # auto: resident on CUDA, no capture
    wp.synchronize_device(device)
    t1 = time.perf_counter()
    calls = [0]
    step = sim.solver.step

    def counted(*args, **kwargs):
        calls[0] += 1
        return step(*args, **kwargs)

    sim.solver.step = counted
    sim.step(every)
    wp.synchronize_device(device)
    t2 = time.perf_counter()
    sim.step(every)
    wp.synchronize_device(device)
    t3 = time.perf_counter()
    return dict(build=t1 - t0, first=t2 - t1, next=t3 - t2, captured=calls[0])


def main() -> None:
    p = harness.parser(__doc__, csv_file="startup")
    p.add_argument("--every", default="10,100,1000,20000", help="output_every values")
    p.add_argument("--repeats", type=int, default=3, help="fresh simulations per point")
    args = p.parse_args()
    device = harness.init_device(args.device)
    chunk = simulation.CAPTURE_CHUNK
    measure(device, 10, chunk)  # compile and load the kernels
    h = harness.header(device)
    stamp = dict(**harness.device_fields(device), machine=h["cpu"] if device.is_cpu else h[
        "device_name"], warp=h["warp"], commit=h["commit"], date=h["date"])
    print(f"start-up of cantilever_gravity 14x4 float32 on {harness.describe(device)} "
          f"({stamp['machine']}), Warp {stamp['warp']}, commit {stamp['commit']}, {stamp['date']}; "
          f"CAPTURE_CHUNK = {chunk}")
    table = harness.Table(("output_every", 12, ""), ("policy", 8, ""), ("captured", 9, ""),
                          ("build s", 9, ".3f"), ("first s", 9, ".4f"), ("next s", 9, ".4f"),
                          ("capture s", 10, ".4f"), ("startup s", 10, ".3f"))
    print(table.header())
    rows = []
    for every in (int(e) for e in args.every.split(",")):
        for policy, size in (("chunked", chunk), ("whole", WHOLE)):
            repeats = 1 if policy == "whole" and every >= 1000 else args.repeats
            runs = [measure(device, every, size) for _ in range(repeats)]
            med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
            row = dict(stamp, output_every=every, policy=policy, chunk=min(size, every),
                       repeats=repeats, captured=int(med["captured"]), build_s=med["build"],
                       first_frame_s=med["first"], next_frame_s=med["next"],
                       capture_s=med["first"] - med["next"],
                       startup_s=med["build"] + med["first"])
            rows.append(row)
            print(table.row(every, policy, row["captured"], row["build_s"], row["first_frame_s"],
                            row["next_frame_s"], row["capture_s"], row["startup_s"]), flush=True)
    simulation.CAPTURE_CHUNK = chunk
    print(f"wrote {harness.write_csv(harness.csv_path(args, device), rows, device=device)}")


if __name__ == "__main__":
    sys.exit(main())
