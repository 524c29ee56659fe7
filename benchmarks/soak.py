"""Soak: many steps of a scene through the full runner (series.csv every frame; --usd: the USD
stage too, which grows by design; no plot: its matplotlib import would count as growth), sampling
RSS [MiB] and wall time [s] --samples times; prints the RSS growth after the first 10% of the run
and the total-energy band (max − min) over the first and last 10% of frames.
"""

import resource
import time
from pathlib import Path

import numpy as np

import harness
from warp_fvm import OutputOptions, RunControl, load_scene, run_scene


def rss_mib() -> float:
    """Resident memory of this process [MiB]."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def main():
    p = harness.parser(__doc__, csv_file="soak")
    p.add_argument("--scene", default="cantilever_gravity")
    p.add_argument("--steps", type=int, default=1_000_000)
    p.add_argument("--samples", type=int, default=50)
    p.add_argument("--usd", action="store_true")
    a = p.parse_args()
    harness.init_device(a.device)
    scene = load_scene(a.scene, [f"time.duration={a.steps * load_scene(a.scene).time.dt!r}"])
    every = scene.time.output_every
    stride = max(1, -(-scene.time.steps // every) // a.samples)  # frames per sample
    samples, start, calls = [], time.perf_counter(), [0]

    def sample() -> bool:  # called by the runner before each output frame's steps
        if calls[0] % stride == 0:
            samples.append((calls[0] * every, time.perf_counter() - start, rss_mib()))
            print("step {:>10,}  {:8.1f} s  RSS {:8.1f} MiB".format(*samples[-1]), flush=True)
        calls[0] += 1
        return False

    out = Path("out") / "soak"
    result = run_scene(scene, a.device, out, outputs=OutputOptions(usd=a.usd, plot=False),
                       control=RunControl(should_stop=sample, keep_frames=False))
    samples.append((result.steps, time.perf_counter() - start, rss_mib()))
    series = np.genfromtxt(out / "series.csv", delimiter=",", names=True)
    totals, rss = series["total"], np.array([s[2] for s in samples])
    tenth = max(1, len(totals) // 10)
    print(f"\n{a.scene} on {a.device}: {result.steps:,} steps, {result.frame_count:,} frames in "
          f"{result.wall_time:.1f} s ({result.steps_per_second:,.0f} steps/s with outputs)")
    print(f"RSS start {rss[0]:.1f} MiB, end {rss[-1]:.1f} MiB, growth after the first 10%: "
          f"{rss[len(rss) // 10:].max() - rss[len(rss) // 10]:+.2f} MiB")
    print(f"total-energy band: first 10% {np.ptp(totals[:tenth]):.4g} J, last 10% "
          f"{np.ptp(totals[-tenth:]):.4g} J (largest elastic energy "
          f"{series['elastic'].max():.4g} J)")
    rows = [dict(step=step, wall_s=wall, rss_mib=rss) for step, wall, rss in samples]
    print(f"wrote {harness.write_csv(harness.csv_path(a, a.device), rows, device=a.device)}")


if __name__ == "__main__":
    main()
