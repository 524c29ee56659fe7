"""What the outputs cost (docs/outputs.md): wall time, peak memory and disk of runs with and
without USD and VTU, the streamed USD writer against the frame count, and energy.png of a long
series; each measurement in a fresh Python process (its peak memory: ``_peak_mb``).

* ``run``: ``free_compressed`` on 100 × 50 cells (10,000 triangles), dt = 4e-4 s, 10,000 steps,
  a frame every 10 or every step, for each output set of ``OUTPUTS``; ``total``: the process's
  wall time, ``loop``: the run loop's, ``ratio``: that over the same frames without outputs.
* ``usd_writer``: ``UsdWriter`` alone fed synthetic frames of that mesh (``--quick``: ≤ 10k).
* ``energy_plot``: drawing energy.png from a series of 10⁵ frames.
Writes every table's rows to ``OUT/output_cost_<--tag>.csv``.
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import harness

ROOT = Path(__file__).resolve().parents[1]
SCENE = ["free_compressed", "mesh.cells=[100,50]", "time.dt=4e-4", "time.duration=4.0",
         "initial.stretch=[0.99,1.0]"]
OUTPUTS = {"none": {"usd": False}, "usd": {"usd": True}, "vtk": {"usd": False, "vtk": True},
           "vtk_zlib": {"usd": False, "vtk": True, "vtk_compress": "zlib"}}
FIELDS = ["study", "frames", "outputs", "loop_s", "total_s", "ratio", "peak_mb", "peak_ratio",
          "base_mb", "disk_mb"]
# the rows of the two Markdown tables (added_mb = peak_mb - base_mb)
RUN_ROW = ("| {study} | {frames:,} | {outputs} | {loop_s:.2f} | {total_s:.2f} | {ratio:.2f} | "
           "{peak_mb:.0f} | {peak_ratio:.2f} | {disk_mb:.0f} |")
WRITER_ROW = ("| {study} | {frames:,} | {outputs} | {loop_s:.2f} | {ms_per_frame:.2f} | "
              "{peak_mb:.0f} | {added_mb:.0f} | {disk_mb:.0f} |")


def _peak_mb() -> float:
    """This process's peak resident memory [MB]: VmHWM where /proc has it (Linux), which a new
    program starts afresh (``ru_maxrss`` keeps the parent's peak across exec)."""
    try:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmHWM")) / 1024.0
    except (OSError, StopIteration):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def child_run(spec: dict) -> dict:
    """One whole run as ``warp-fvm run`` does it (without the summary)."""
    start = time.perf_counter()
    from warp_fvm.cli.console import select_device
    from warp_fvm.io.scene import load_scene
    from warp_fvm.sim.runner import OutputOptions, RunControl, run_scene

    scene = load_scene(SCENE[0], SCENE[1:] + [f"time.output_every={spec['every']}"])
    result = run_scene(scene, select_device("cpu"), spec["dir"],
                       outputs=OutputOptions(plot=False, **OUTPUTS[spec["outputs"]]),
                       control=RunControl(keep_frames=False))
    assert result.failure is None, result.failure
    return {"frames": result.frame_count, "loop_s": result.wall_time,
            "total_s": time.perf_counter() - start, "peak_mb": _peak_mb()}


def child_writer(spec: dict) -> dict:
    """``spec['frames']`` synthetic frames through the streamed writer."""
    import numpy as np

    from warp_fvm.core.mesh import rectangle

    mesh, rng = rectangle(5.0, 2.5, cells=(100, 50)), np.random.default_rng(0)
    x0 = mesh.vertices
    v, energy = rng.standard_normal(x0.shape), rng.random(mesh.triangle_count)
    base = _peak_mb()
    from warp_fvm.io.usd import UsdWriter

    writer = UsdWriter(Path(spec["dir"]) / "s.usd", "s", mesh.triangles, 100.0)
    start = last = time.perf_counter()  # after pxr's import and the stage's set-up
    for k in range(spec["frames"]):
        writer.add_frame(k, 0.01 * k, 10 * k, x0 + 1e-3 * np.sin(0.01 * k) * v, v, energy)
        if time.perf_counter() - last > 5.0:  # as the run loop's flush
            writer.save()
            last = time.perf_counter()
    writer.close()
    return {"frames": spec["frames"], "loop_s": time.perf_counter() - start,
            "peak_mb": _peak_mb(), "base_mb": base}


def child_plot(spec: dict) -> dict:
    """energy.png of a synthetic series of ``spec['frames']`` frames."""
    import numpy as np

    from warp_fvm.io.plots import energy_figure

    t = np.arange(spec["frames"]) * 1e-3
    kinetic = 0.5 + 0.5 * np.sin(2 * np.pi * 3.1 * t)
    series = {"time": t, "kinetic": kinetic, "elastic": 1.0 - kinetic, "gravity": 0 * t,
              "external_work": 0 * t, "total": 1.0 + 1e-4 * t}
    start = time.perf_counter()
    energy_figure(series).savefig(Path(spec["dir"]) / "energy.png")
    return {"frames": spec["frames"], "loop_s": time.perf_counter() - start,
            "peak_mb": _peak_mb()}


def measure(kind: str, spec: dict) -> dict:
    """Run one measurement in a fresh process in a scratch folder; adds its disk size [MB]."""
    with tempfile.TemporaryDirectory(prefix="output_cost_", ignore_cleanup_errors=True) as tmp:
        spec, folder = dict(spec, dir=tmp), Path(tmp)
        proc = subprocess.run([sys.executable, __file__, "--child", kind, json.dumps(spec)],
                              capture_output=True, text=True, check=False,
                              env=dict(os.environ, PYTHONPATH=str(ROOT)))
        if proc.returncode != 0:
            raise RuntimeError(f"{kind} {spec}: {proc.stderr[-2000:]}")
        out = json.loads(proc.stdout.strip().splitlines()[-1])
        out["disk_mb"] = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file()) / 2**20
        return out


def interleaved(kind: str, specs: list[dict], repeats: int) -> list[dict]:
    """Per spec the fastest of ``repeats`` measurements taken in turns (so that a busy spell of
    the shared machine does not fall on one spec alone), with the largest peak memory."""
    runs = [[measure(kind, spec) for spec in specs] for _ in range(repeats)]
    return [dict(min(rs, key=lambda r: r["loop_s"]), peak_mb=max(r["peak_mb"] for r in rs))
            for rs in zip(*runs)]


def main() -> None:
    parser = harness.parser(__doc__.split("\n\n")[0], device=False,
                            quick="writer study up to 10k frames", out=harness.RESULTS)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--tag", default="cpu_dev2core", help="file name tag of the machine")
    parser.add_argument("--child", nargs=2, metavar=("KIND", "SPEC"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child = {"run": child_run, "writer": child_writer, "plot": child_plot}[args.child[0]]
        print(json.dumps(child(json.loads(args.child[1]))))
        return

    rows = []
    print(f"# output cost on {(h := harness.header())['cpu']}, {h['cores']} cores; "
          "10,000 triangles\n\n| study | frames | outputs | loop [s] | total [s] | ratio (loop) "
          "| peak [MB] | peak ratio | disk [MB] |\n" + "|---" * 9 + "|")
    for every, names in ((10, ["none", "usd", "vtk", "vtk_zlib"]), (1, ["none", "usd"])):
        results = interleaved("run", [{"every": every, "outputs": n} for n in names],
                              args.repeats)
        for name, r in zip(names, results):
            rows.append(dict(r, study="run", outputs=name, ratio=r["loop_s"] / results[0]["loop_s"],
                             peak_ratio=r["peak_mb"] / results[0]["peak_mb"]))
            print(RUN_ROW.format(**rows[-1]), flush=True)
    print("\n| study | frames | writer | write [s] | ms/frame | peak [MB] | peak − before "
          "the writer [MB] | disk [MB] |\n" + "|---" * 8 + "|")
    for n in [1000, 10_000] + ([] if args.quick else [100_000]):
        r = interleaved("writer", [{"frames": n}], 1 if n > 10_000 else args.repeats)[0]
        rows.append(dict(r, study="usd_writer", frames=n, outputs="streamed",
                         ms_per_frame=1e3 * r["loop_s"] / n, added_mb=r["peak_mb"] - r["base_mb"]))
        print(WRITER_ROW.format(**rows[-1]), flush=True)
    r = interleaved("plot", [{"frames": 100_000}], args.repeats)[0]
    rows.append(dict(r, study="energy_plot", frames=100_000, outputs="energy.png"))
    print(f"\nenergy.png of 100,000 frames: {r['loop_s']:.2f} s, peak {r['peak_mb']:.0f} MB")
    path = harness.write_csv(args.out / f"output_cost_{args.tag}.csv", rows, FIELDS, fmt=".4g")
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
