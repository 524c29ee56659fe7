"""Turek & Hron's CSM3 benchmark (``csm3_problem.py``, docs/validation.md section 6): both strain
schemes at 0.9 × their critical step (mixed precision) on 70 × 4 to 560 × 32 cells, a series'
mesh limit (``limit``), each whole period of a 10 s run and ``scenes/csm3.toml`` timed as shipped.
Writes OUT/csm3.csv, OUT/csm3_periods.csv and OUT/csm3.png (on a GPU csm3_<gpu>: csm3_h100.*).
"""

import itertools
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/, for harness.py
sys.path.insert(0, str(Path(__file__).resolve().parent))
import harness  # noqa: E402
from csm3_problem import (PAPER, ROOT, SAMPLE, Config, errors, estimate, run,  # noqa: E402
                          sample_tip, warm_up)
from warp_fvm import Simulation, load_scene  # noqa: E402

MESHES = ((70, 4), (140, 8), (280, 16), (560, 32))  # nx × ny, the cell size halved each time
SERIES = [("edge", "right", MESHES[:3]), ("triangle", "right", MESHES),  # slower to converge
          ("edge", "alternate", MESHES[:2]), ("triangle", "alternate", MESHES[:2])]
QUICK_SERIES = [("edge", "right", MESHES[:2]), ("triangle", "right", MESHES[:1])]
MARKERS = dict(zip([series[:2] for series in SERIES], "os^v"))  # of each series in the plot
LINES = {"edge": "-", "triangle": ":"}  # line style of each scheme in the plot
ERRORS = (("uy_amplitude", "C3", "o-"), ("frequency", "C2", "s-"))  # key, colour, style
LONG = Config(140, 8, "edge")  # the 10 s run of the window study
LONG_DURATION = 10.0  # s: the span of the paper's plots
QUANTITIES = ("uy_amplitude", "frequency", "uy_mean", "ux_mean")
PERIOD_COLUMNS = ("t_first", "t_last", "frequency", "uy_mean", "uy_amplitude", "uy_min",
                  "uy_max", "ux_mean", "ux_amplitude")
COLUMNS = ("scheme", "diagonal", "cells", "nx", "ny", "triangles", "method", "precision",
           "dt", "dt_over_limit", "steps", "simulated", *PERIOD_COLUMNS[2:], "frequency_error",
           "uy_amplitude_error", "uy_mean_error", "ux_mean_error", "ux_amplitude_error", "error",
           "wall_s", "setup_s", "device", "failure")
TABLE = harness.Table(  # the row keys, their console widths and formats
    ("scheme", -8, ""), ("diagonal", -9, ""), ("cells", 7, ""), ("triangles", 9, ""),
    ("dt", 9, ".3e"), ("steps", 7, ""), ("uy_mean", 9, ".6f"), ("uy_amplitude", 12, ".6f"),
    ("uy_amplitude_error", 18, ".2%"), ("frequency", 9, ".4f"), ("frequency_error", 15, ".2%"),
    ("ux_mean", 9, ".6f"), ("ux_amplitude", 12, ".6f"), ("wall_s", 7, ".2f"), ("failure", -7, ""))
PERIOD_TABLE = harness.Table(*((key, max(len(key), 9), ".6g") for key in
                               (*PERIOD_COLUMNS, "uy_amplitude_error", "frequency_error")))


def percent(value: float, key: str) -> float:
    """The error of ``value`` against the paper's ``key`` [%]."""
    return 100 * (value / PAPER[key] - 1)


def limit(rows: list[dict], key: str) -> tuple[float, float]:
    """(limit, observed order p) of ``key`` over the last three meshes refined by 2: p = log₂
    |d₁/d₂|, u∞ = u₃ + (u₃ − u₂)/(2^p − 1), p = 2 assumed outside [1, 4] (NaN: < 3 meshes)."""
    if len(rows) < 3:
        return float("nan"), float("nan")
    a, b, c = (r[key] for r in rows[-3:])
    p = np.log2(abs((b - a) / (c - b))) if c != b and b != a else float("nan")
    q = p if 1.0 <= p <= 4.0 else 2.0
    return float(c + (c - b) / (2.0**q - 1.0)), float(p)


def study(device: str, quick: bool = False) -> tuple[list[dict], dict, dict]:
    """CSV rows of every mesh of every series (printed as a table), their limits, the long run."""
    warm_up(device)
    print(TABLE.header())
    rows, limits, results = [], {}, {}
    for scheme, diagonal, meshes in (QUICK_SERIES if quick else SERIES):
        sel = []
        for nx, ny in meshes:
            c = Config(nx, ny, scheme, diagonal=diagonal)
            r = results[scheme, diagonal, nx, ny] = run(c, device)
            sel.append({"device": device, **{k: getattr(c, k) for k in COLUMNS if hasattr(c, k)},
                        **{k: r[k] for k in COLUMNS if k in r}})
            print(TABLE.line(sel[-1]), flush=True)
        rows += sel
        limits[scheme, diagonal] = {k: limit(sel, k) for k in QUANTITIES}
    long = None
    if not quick:
        r = run(LONG, device, duration=LONG_DURATION)
        per = (estimate(r["t"], r["ux"], r["uy"], 1, k) for k in range(100))
        long = {"result": r,
                "periods": list(itertools.takewhile(lambda e: np.isfinite(e["frequency"]), per))}
    return rows, limits, {"results": results, "long": long}


def scene_run(device: str, repeats: int = 3) -> dict:
    """``scenes/csm3.toml`` as shipped, sampled as ``run`` does, ``repeats`` times: the run of the
    best stepping wall time [s] (its estimates and setup: scene, mesh file, model), all walls."""
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        sim = Simulation(load_scene(ROOT / "scenes" / "csm3.toml"), device)
        setup = time.perf_counter() - start
        runs.append(sample_tip(sim, max(1, int(round(SAMPLE / sim.dt))), sim.scene.time.duration))
        runs[-1]["setup_s"] += setup
    return {**min(runs, key=lambda r: r["wall_s"]), "walls": [r["wall_s"] for r in runs],
            "scheme": sim.model.scheme, "cells": "scene"}


def plot(rows, limits, extra, path: Path) -> None:
    """u_y(A) of the first period, the 10 s run with its per-period errors, errors over meshes."""
    fig, (a1, a2, a3) = harness.figure(1, 3, figsize=(16, 4.6))
    for (scheme, diagonal, nx, ny), r in extra["results"].items():
        if diagonal == "right":
            a1.plot(r["t"], 1e3 * r["uy"], lw=1.0, ls=LINES[scheme], label=f"{scheme} {nx}x{ny}")
    for ax in (a1, a2):
        for sign, label in ((-1, "paper: min, max"), (1, None)):
            ax.axhline(1e3 * (PAPER["uy_mean"] + sign * PAPER["uy_amplitude"]), color="k",
                       lw=0.7, ls="--", label=label)
        ax.set(xlabel="t [s]", ylabel="u_y(A) [mm]")
    a1.set_title("first period after release (right diagonals)")
    a1.legend(fontsize=7)
    if long := extra.get("long"):
        a2.plot(long["result"]["t"], 1e3 * long["result"]["uy"], lw=0.6, color="C0",
                label=f"edge {LONG.cells}")
        ax2 = a2.twinx()
        mids = [0.5 * (e["t_first"] + e["t_last"]) for e in long["periods"]]
        for key, color, style in ERRORS:
            ax2.plot(mids, [percent(e[key], key) for e in long["periods"]], style, color=color,
                     ms=3, label=key.removeprefix("uy_"))
        ax2.set_ylabel("per-period error against the paper [%]")
        ax2.legend(fontsize=7, loc="center right")
        a2.set_title(f"{LONG_DURATION:g} s from rest: each whole period")
        a2.legend(fontsize=7, loc="lower left")
    for (scheme, diagonal), marker in MARKERS.items():
        sel = [r for r in rows if (r["scheme"], r["diagonal"]) == (scheme, diagonal)]
        for key, color, _ in ERRORS if sel else ():  # nothing for a series not run
            a3.semilogy([r["ny"] for r in sel], [100 * abs(r[f"{key}_error"]) for r in sel],
                        marker=marker, color=color, ls=LINES[scheme],
                        label=f"{key.removeprefix('uy_')}, {scheme} {diagonal}")
    for key, color, _ in ERRORS:  # the edge scheme's mesh limit
        if np.isfinite(value := limits["edge", "right"][key][0]):
            a3.axhline(abs(percent(value, key)), color=color, lw=0.8, ls="--")
    a3.axhline(0.3, color="0.5", lw=0.6)
    a3.axhline(0.5, color="0.5", lw=0.6, ls="-.")
    a3.set(xlabel="cells through the thickness n_y (n_x = 17.5 n_y)",
           ylabel="|error| against the paper [%]",
           title="dashed: edge-scheme mesh limit; grey: 0.3 %, 0.5 %")
    a3.legend(fontsize=6)
    for ax in (a1, a2, a3):
        ax.grid(alpha=0.3, which="both")
    harness.save(fig, path)


def main(argv=None):
    p = harness.parser(__doc__, quick="two edge meshes, one triangle mesh, no 10 s run",
                       out="docs")
    p.add_argument("--repeats", type=int, default=3, help="timed runs of the shipped scene")
    a = p.parse_args(argv)
    device = str(harness.init_device(a.device))
    start = time.perf_counter()
    print(f"CSM3 on {device}, the paper: " + ", ".join(f"{k} {v}" for k, v in PAPER.items()))
    rows, limits, extra = study(device, a.quick)
    for (scheme, diagonal), lim in limits.items():
        if np.isfinite(lim["frequency"][0]):
            print(f"mesh limit {scheme} {diagonal}: " + ", ".join(
                f"{k} {v:.5g} ({percent(v, k):+.2f} %, p = {order:.2f})"
                for k, (v, order) in lim.items()))
    if long := extra["long"]:
        print(f"{LONG.scheme} {LONG.cells}, {LONG_DURATION:g} s, each whole period:\n"
              f"{PERIOD_TABLE.header()}")
        for e in long["periods"]:
            print(PERIOD_TABLE.line({**e, **errors(e)}))
    scene = scene_run(device, a.repeats)
    print(f"scenes/csm3.toml: stepping {', '.join(f'{w:.2f}' for w in scene['walls'])} s (the "
          f"row: the best), setup {scene['setup_s']:.2f} s")
    print(TABLE.line({**scene, "diagonal": "right"}))
    out, suffix = a.out, harness.device_tag(device)  # suffix "" on the CPU, "_h100" on an H100
    summary = [dict(scheme=s, diagonal=d, cells="limit", **{k: v for k, (v, _) in lim.items()},
                    **{f"{k}_order": o for k, (_, o) in lim.items()}, device=device)
               for (s, d), lim in limits.items()]
    harness.write_csv(out / f"csm3{suffix}.csv",
                      rows + summary + [{**scene, "diagonal": "right", "device": device}],
                      COLUMNS + tuple(f"{k}_order" for k in QUANTITIES), device=device)
    if long:
        harness.write_csv(out / f"csm3_periods{suffix}.csv",
                          [{"period": k + 1, **{key: e[key] for key in PERIOD_COLUMNS}}
                           for k, e in enumerate(long["periods"])], device=device)
    plot(rows, limits, extra, out / f"csm3{suffix}.png")
    print(f"wrote {out}/csm3{suffix}.* in {time.perf_counter() - start:.0f} s")
    return rows, limits, extra, scene


if __name__ == "__main__":
    main()
