"""CSM3 against the independent P2 reference: its convergence table, our configurations' error
against it and the paper on the same window, and the error-vs-wall-time chart.

    python benchmarks/validation/reference/study.py [--device cpu] [--quick]

1. Reference convergence: every stored series ``csm3_p2_<nx>x<ny>_dt<dt>_<clamp>.csv`` of this
   folder (made by ``csm3_p2_newmark.py``) measured by ``peaks.swing``/``peaks.companion`` over
   the first whole period after release (the window of docs/validation.md §6) →
   ``convergence.csv``; the 140 × 8, Δt = 1 ms series is the reference (``REFERENCE``; the
   finer 280 × 16 one bounds its mesh error).
   The long series ``csm3_p2long_*.csv`` (10 s) measured period by period → ``periods.csv``.
2. Ours: warp_fvm configurations (strain scheme × mesh × dt factor × precision, symplectic
   Euler, ``csm3_problem.run``: the same estimator, the same window) → ``against.csv``
   with the amplitude and frequency errors against the reference and against the paper, and
   the wall time of the stepping loop (best of ``--repeat``).
3. ``docs/csm3_reference.png``: error against the reference vs wall time; the cheapest
   configuration within ``TARGET`` (0.3 %) of the reference in amplitude and frequency is named.
   The edge + node strain blend of ``alpha_blend.py`` (not a scheme of the package) is drawn
   apart at its estimated wall (``blend_points``).

Each CSV carries the harness header (device, Warp, commit, date: ``benchmarks/harness.py``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE.parents[1]))  # benchmarks/, for harness.py
import csm3_problem  # noqa: E402
import harness  # noqa: E402
import peaks  # noqa: E402

TARGET = 0.003  # amplitude and frequency within 0.3 % of the reference
REFERENCE = "csm3_p2_140x8_dt0.001_arc.csv"  # the series the comparisons are against
PAPER = csm3_problem.PAPER


def series_files() -> list[Path]:
    return sorted(HERE.glob("csm3_p2_*.csv"))


def describe(path: Path) -> dict:
    """nx, ny, dt, clamp of a stored series from its name."""
    cells, dt, clamp = path.stem[len("csm3_p2_"):].split("_")
    nx, ny = (int(v) for v in cells.split("x"))
    return {"nx": nx, "ny": ny, "dt": float(dt[2:]), "clamp": clamp}


def load(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t [s], ux, uy [m] of a stored series."""
    with open(path) as f:  # the header's comment lines, then the column names
        data = np.loadtxt((line for line in f if not line.startswith("#")), delimiter=",",
                          skiprows=1)
    return data[:, 0], data[:, 1], data[:, 2]


def measure(t, ux, uy, periods: int = 1) -> dict:
    """Frequency [Hz], u_y and u_x mean and amplitude [m] over the first ``periods``."""
    y = peaks.swing(t, uy, periods=periods)
    x = peaks.companion(t, ux, y)
    return {"frequency": y.frequency, "uy_mean": y.mean, "uy_amplitude": y.amplitude,
            "ux_mean": x.mean, "ux_amplitude": x.amplitude, "t_first": y.t_first,
            "t_last": y.t_last}


def reference() -> dict:
    """The measured ``REFERENCE`` series. The finer 280 × 16 series (``convergence.csv``) moves
    it by far less than its ±0.1 % (docs/validation.md §9), so the comparisons stay against
    140 × 8 (the numbers of the consistent-mass and blend tables too)."""
    path = HERE / REFERENCE
    return {"file": path.name, **describe(path), **measure(*load(path))}


def convergence_rows() -> list[dict]:
    rows = []
    for p in series_files():
        rows.append({"file": p.name, **describe(p), **measure(*load(p))})
    return rows


def period_rows() -> list[dict]:
    """Each whole period of the long stored series ``csm3_p2long_*.csv`` (period k from the
    k-th minimum of u_y, k = 0 the first after release) and all of them together."""
    rows = []
    for path in sorted(HERE.glob("csm3_p2long_*.csv")):
        t, ux, uy = load(path)
        k = 0
        while True:
            y = peaks.swing(t, uy, periods=1, first=k)
            if not np.isfinite(y.frequency):
                break
            x = peaks.companion(t, ux, y)
            rows.append({"file": path.name, "period": k + 1, "t_first": y.t_first,
                         "t_last": y.t_last, "frequency": y.frequency, "uy_mean": y.mean,
                         "uy_amplitude": y.amplitude, "ux_mean": x.mean,
                         "ux_amplitude": x.amplitude})
            k += 1
        y = peaks.swing(t, uy, periods=k, first=0)
        rows.append({"file": path.name, "period": f"1-{k}", "t_first": y.t_first,
                     "t_last": y.t_last, "frequency": y.frequency, "uy_mean": y.mean,
                     "uy_amplitude": y.amplitude, "ux_mean": float("nan"),
                     "ux_amplitude": float("nan")})
    return rows


CONFIGS = (  # scheme, nx, ny, precision, dt factor
    ("edge", 70, 4, "mixed", 0.9), ("edge", 100, 6, "mixed", 0.9),
    ("edge", 100, 8, "mixed", 0.9), ("edge", 120, 8, "mixed", 0.9),
    ("edge", 140, 6, "mixed", 0.9),
    ("edge", 140, 8, "mixed", 0.9), ("edge", 140, 8, "float64", 0.9),
    ("edge", 140, 8, "float32", 0.9), ("edge", 140, 8, "mixed", 0.45),
    ("edge", 200, 12, "mixed", 0.9), ("edge", 280, 16, "mixed", 0.9),
    ("triangle", 140, 8, "mixed", 0.9), ("triangle", 280, 16, "mixed", 0.9),
)
QUICK = (("edge", 70, 4, "mixed", 0.9), ("triangle", 70, 4, "mixed", 0.9))


def ours(configs, device: str, repeat: int) -> list[dict]:
    """Run each configuration (best of ``repeat`` by wall time): its measured swing."""
    rows = []
    csm3_problem.warm_up(device)
    for scheme, nx, ny, precision, factor in configs:
        c = csm3_problem.Config(nx, ny, scheme, precision=precision, factor=factor)
        runs = [csm3_problem.run(c, device) for _ in range(repeat)]
        r = min(runs, key=lambda r: r["wall_s"])
        row = {"scheme": scheme, "cells": c.cells, "triangles": r["triangles"],
               "precision": precision, "dt_factor": factor, "dt": r["dt"],
               "wall_s": r["wall_s"], "failure": r["failure"]}
        for k in ("frequency", "uy_mean", "uy_amplitude", "ux_mean", "ux_amplitude"):
            row[k] = r[k]
        rows.append(row)
        print(f"ran {scheme} {c.cells} {precision} {factor:g}: {r['wall_s']:.2f} s", flush=True)
    return rows


def versus_ref(row: dict, ref: dict) -> dict:
    """``row`` with ``uy_amplitude_vs_ref`` and ``frequency_vs_ref``: its ratios to ``ref``
    minus 1."""
    return dict(row, **{f"{k}_vs_ref": row[k] / ref[k] - 1.0
                        for k in ("uy_amplitude", "frequency")})


def compare(rows: list[dict], ref: dict) -> list[dict]:
    """The rows with their amplitude and frequency errors against ``ref`` and the paper."""
    out = []
    for row in rows:
        row = dict(row)
        for k in ("uy_amplitude", "frequency"):
            row[f"{k}_vs_ref"] = row[k] / ref[k] - 1.0
            row[f"{k}_vs_paper"] = row[k] / PAPER[k] - 1.0
        row["error_vs_ref"] = max(abs(row["uy_amplitude_vs_ref"]), abs(row["frequency_vs_ref"]))
        out.append(row)
        print(f"{row['scheme']:8s} {row['cells']:7s} {row['precision']:7s} "
              f"{row['dt_factor']:4.2f}: amplitude {100 * row['uy_amplitude_vs_ref']:+.3f} % "
              f"(paper {100 * row['uy_amplitude_vs_paper']:+.3f} %), frequency "
              f"{100 * row['frequency_vs_ref']:+.3f} % (paper "
              f"{100 * row['frequency_vs_paper']:+.3f} %), {row['wall_s']:.2f} s")
    return out


def reread(path: Path) -> list[dict]:
    """Rows of an earlier ``against.csv`` (the runs, not their errors)."""
    rows = harness.read_csv(path)
    numeric = ("triangles", "dt_factor", "dt", "wall_s", "frequency", "uy_mean",
               "uy_amplitude", "ux_mean", "ux_amplitude")
    keep = ("scheme", "cells", "precision", "failure") + numeric
    return [{k: (float(r[k]) if k in numeric else r[k]) for k in keep} for r in rows]


def blend_points() -> list[tuple[float, float, str]]:
    """(estimated wall [s], error vs the reference, cells) of the edge + node strain blend
    (``alpha_blend.py``: ``alpha_blend_0175.csv`` and ``alpha_blend_cost.csv``); [] without them.
    Not a configuration of the package: drawn apart, never the chart's cheapest."""
    runs, cost = HERE / "alpha_blend_0175.csv", HERE / "alpha_blend_cost.csv"
    if not (runs.exists() and cost.exists()):
        return []
    wall = {r["cells"]: float(r["estimated_wall_s"]) for r in harness.read_csv(cost)}
    out = []
    for r in harness.read_csv(runs):
        err = max(abs(float(r["uy_amplitude_vs_ref"])), abs(float(r["frequency_vs_ref"])))
        if np.isfinite(wall.get(r["cells"], float("nan"))):
            out.append((wall[r["cells"]], err, r["cells"]))
    return out


def chart(rows: list[dict], path: Path, device: str) -> dict | None:
    ok = [r for r in rows if not r["failure"]]
    within = [r for r in ok if r["error_vs_ref"] <= TARGET]
    best = min(within, key=lambda r: r["wall_s"]) if within else None
    fig, ax = harness.figure(figsize=(7, 4.5))
    for scheme, marker in (("edge", "o"), ("triangle", "s")):
        pts = [r for r in ok if r["scheme"] == scheme]
        ax.scatter([r["wall_s"] for r in pts], [100 * r["error_vs_ref"] for r in pts],
                   marker=marker, label=f"{scheme} strain")
        for r in pts:
            ax.annotate(f"{r['cells']} {r['precision']} {r['dt_factor']:g}",
                        (r["wall_s"], 100 * r["error_vs_ref"]), fontsize=6,
                        textcoords="offset points", xytext=(3, 3))
    blend = blend_points()
    if blend:
        ax.scatter([w for w, _, _ in blend], [100 * e for _, e, _ in blend], marker="^",
                   label="edge + node blend α = 0.175 (alpha_blend.py; wall estimated)")
        for w, e, cells in blend:
            ax.annotate(cells, (w, 100 * e), fontsize=6, textcoords="offset points",
                        xytext=(3, -8))
    ax.axhline(100 * TARGET, color="k", lw=0.8, ls="--", label="0.3 % of the reference")
    if best is not None:
        ax.scatter([best["wall_s"]], [100 * best["error_vs_ref"]], s=150, facecolors="none",
                   edgecolors="r", label=f"cheapest within 0.3 %: {best['scheme']} "
                   f"{best['cells']} {best['precision']} ({best['wall_s']:.2f} s)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"wall time of the stepping loop [s] ({device})")
    ax.set_ylabel("max(|amplitude|, |frequency|) error vs P2 reference [%]")
    ax.set_title("CSM3, first period after release: error against the P2 reference")
    ax.legend(fontsize=7)
    print(f"wrote {harness.save(fig, path)}")
    return best


def main(argv=None) -> None:
    p = harness.parser(__doc__.splitlines()[0], quick="70 × 4 only, both schemes", out="docs")
    p.add_argument("--repeat", type=int, default=1, help="runs of each configuration (best)")
    a = p.parse_args(argv)
    device = harness.init_device(a.device)
    conv = convergence_rows()
    for r in conv:
        print(f"P2 {r['nx']}x{r['ny']} dt {r['dt']:g} {r['clamp']}: f {r['frequency']:.6f} Hz, "
              f"u_y {1e3 * r['uy_mean']:.4f} ± {1e3 * r['uy_amplitude']:.4f} mm, u_x "
              f"{1e3 * r['ux_mean']:.4f} ± {1e3 * r['ux_amplitude']:.4f} mm")
    print(f"wrote {harness.write_csv(HERE / 'convergence.csv', conv)}")
    periods = period_rows()
    for r in periods:
        print(f"long series, period {r['period']}: f {r['frequency']:.5f} Hz, u_y "
              f"{1e3 * r['uy_mean']:.4f} ± {1e3 * r['uy_amplitude']:.4f} mm")
    if periods:
        print(f"wrote {harness.write_csv(HERE / 'periods.csv', periods)}")
    ref = reference()
    vs_paper = {k: 100 * (ref[k] / PAPER[k] - 1) for k in ("frequency", "uy_amplitude")}
    print(f"reference {ref['file']}: f {ref['frequency']:.6f} Hz, amplitude "
          f"{1e3 * ref['uy_amplitude']:.4f} mm (paper {PAPER['frequency']} Hz, "
          f"{1e3 * PAPER['uy_amplitude']:.3f} mm: {vs_paper['frequency']:+.3f} %, "
          f"{vs_paper['uy_amplitude']:+.3f} %)")
    suffix = harness.device_tag(device)  # "" on the CPU, "_h100" on an H100
    rows = compare(ours(QUICK if a.quick else CONFIGS, a.device, a.repeat), ref)
    print(f"wrote {harness.write_csv(HERE / f'against{suffix}.csv', rows, device=device)}")
    best = chart(rows, a.out / f"csm3_reference{suffix}.png", a.device)
    if best is None:
        print("no configuration within 0.3 % of the reference")
    else:
        print(f"cheapest within 0.3 % of the reference: {best['scheme']} {best['cells']} "
              f"{best['precision']} dt factor {best['dt_factor']:g}: {best['wall_s']:.2f} s")


if __name__ == "__main__":
    main()
