"""The seed's energy study (§5.1, docs/validation.md#5-the-seeds-energy-study-51): energy plots of
``free_compressed`` and ``traction_release`` and how the total-energy fluctuation shrinks with
the time step and the mesh: symplectic Euler conserves H̃ = H + ½ Δt Σ v·f + O(Δt²), so the
total oscillates in a band of width O(Δt) without drift.

Fluctuation = (max − min of total = K + U + G − W, for ``traction_release`` from t = 0.25 s) over
the initial (``free_compressed``) or the largest elastic energy; float64, 2 s, sampled every 1 ms.
Series: Δt halved on 14 × 4; h halved at Δt = 0.25 ms; both, Δt ∝ h. Writes energy.csv, .png.
"""

import functools
import sys
from pathlib import Path

import numpy as np

from warp_fvm import Simulation, load_scene, quiet

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/, for harness.py
import harness  # noqa: E402
from convergence import fitted_slope, samples  # noqa: E402

SCENES = {"free_compressed": 0.0, "traction_release": 0.25}  # scene: start of the window [s]
RELEASE = 0.2  # traction_release: the traction stops here [s]
DURATION, SAMPLE = 2.0, 1e-3  # [s]
DTS, DT_FIXED = (1e-3, 5e-4, 2.5e-4, 1.25e-4, 6.25e-5), 2.5e-4  # [s]
REFINE = (1, 2, 4, 8)  # cells = 14k × 4k
TABLE = harness.Table(  # the row keys, their console widths and formats
    ("scene", -16, ""), ("model", -11, ""), ("series", -6, ""), ("nx", 3, ""), ("ny", 3, ""),
    ("dt", 9, ".3g"), ("fluctuation", 11, ".3e"), ("min_det_f", 9, ".3f"))
WHAT = {"dt": "vs Δt (14 × 4)", "h": "vs h (Δt = 0.25 ms)", "both": "vs h with Δt ∝ h"}


def history(scene_name: str, dt: float, refine: int = 1, model: str = "stvk",
            duration: float = DURATION) -> np.ndarray:
    """A built-in scene in float64 on 14k × 4k cells (k = refine) every SAMPLE s: shape [frames, 7],
    columns time [s], kinetic, elastic, gravity, external_work, total [J], min_det_f; each run
    once per process, however its arguments are spelt (the figures reuse the study's runs)."""
    return _history(scene_name, dt, refine, model, duration)


@functools.cache
def _history(scene_name, dt, refine, model, duration) -> np.ndarray:
    scene = load_scene(scene_name, ['precision="float64"', f"time.dt={dt!r}",
                                    f"mesh.cells=[{14 * refine},{4 * refine}]",
                                    f'material.model="{model}"'])
    frames = samples(Simulation(scene, "cpu"), int(round(duration / dt)),
                     max(1, int(round(SAMPLE / dt))))
    return np.array([(f.time, f.kinetic, f.elastic, f.gravity, f.external_work, f.total,
                      f.min_det_f) for f in frames])


def fluctuation(scene_name: str, h: np.ndarray) -> float:
    """max − min of the total in the scene's window, relative to its energy scale."""
    t, elastic, total = h[:, 0], h[:, 2], h[:, 5]
    window = t >= SCENES[scene_name] - 1e-12
    scale = elastic[0] if scene_name == "free_compressed" else elastic.max()
    return float(np.ptp(total[window]) / scale)


def study(quick: bool = False):
    """Rows (dicts) of every run and the fitted slope of each (scene, model, series); a slope is
    nan where a run inverted a triangle (min det F ≤ 0: the answer is meaningless)."""
    dts, refine = (DTS[:3], REFINE[:3]) if quick else (DTS, REFINE)
    runs = {"dt": [(1, dt) for dt in dts], "h": [(k, DT_FIXED) for k in refine],
            "both": [(k, 1e-3 / k) for k in refine]}  # (refine, dt) of each series
    plan = [(name, "stvk", series) for name in SCENES for series in runs]
    plan += [("traction_release", "neo_hookean", series) for series in ("h", "both")]
    rows, slopes = [], {}
    for name, model, series in plan:
        sel = []
        for k, dt in runs[series]:
            h = history(name, dt, k, model)
            sel.append({"scene": name, "model": model, "series": series, "nx": 14 * k,
                        "ny": 4 * k, "dt": dt, "fluctuation": fluctuation(name, h),
                        "min_det_f": float(h[:, 6].min())})
        x = [r["dt"] if series == "dt" else 1.0 / r["nx"] for r in sel]
        ok = all(r["min_det_f"] > 0 for r in sel)
        slopes[name, model, series] = (fitted_slope(x, [r["fluctuation"] for r in sel]) if ok
                                       else np.nan)
        rows += sel
    return rows, slopes


def plot_energies(scene_name: str, path: Path):
    """The energies of the 14 × 4 run at Δt = 1 ms, and the total of runs refined in h and Δt."""
    h = history(scene_name, 1e-3)
    t = h[:, 0]
    fig, axes = harness.figure(1, 2, figsize=(12, 4.2), gridspec_kw={"width_ratios": [3, 2]})
    for col, label, color in ((1, "kinetic", "C0"), (2, "elastic", "C1"), (3, "gravity", "C2"),
                              (4, "external work", "C4"), (5, "total = K + U + G − W", "k")):
        if col != 4 or np.ptp(h[:, col]) > 0:  # gravity is shown even where it is 0
            axes[0].plot(t, h[:, col], color=color, lw=1.0, label=label)
    running = np.cumsum(h[:, 5]) / np.arange(1, len(t) + 1)
    axes[0].plot(t, running, color="orange", lw=1.5, label="running mean of total")
    for k, color in ((1, "k"), (2, "C3"), (4, "C0")):  # the seed's Fig. 18: the band shrinks
        hk = history(scene_name, 1e-3 / k, k)
        axes[1].plot(hk[:, 0], hk[:, 5] - hk[0, 5], color=color, lw=0.9,
                     label=f"{14 * k} × {4 * k} cells, Δt = {1 / k:g} ms, min det F "
                           f"{hk[:, 6].min():.2f}")
    if scene_name == "traction_release":
        axes[0].axvline(RELEASE, color="r", ls="--", lw=1, label=f"release, t = {RELEASE} s")
        axes[1].axvline(RELEASE, color="r", ls="--", lw=1)
    axes[0].set(ylabel="energy [J]", title=f"{scene_name} (14 × 4 cells, Δt = 1 ms, float64)")
    axes[1].set(ylabel="total − total(0) [J]",
                title="total energy: mesh and step refined together")
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.legend(fontsize=8)  # loc "best"
        ax.grid(alpha=0.3)
    harness.save(fig, path)


def plot_fluctuation(rows, slopes, path: Path):
    """The fluctuation against Δt (series dt) and against h (series h and both)."""
    fig, (a1, a2) = harness.figure(1, 2, figsize=(14, 4.6), gridspec_kw={"width_ratios": [2, 3]})
    for (name, model, series), s in slopes.items():
        sel = [r for r in rows if (r["scene"], r["model"], r["series"]) == (name, model, series)]
        marker = "o" if name == "free_compressed" else ("s" if model == "stvk" else "^")
        fit = f"slope {s:.2f}" if np.isfinite(s) else "triangles invert"
        y = [r["fluctuation"] for r in sel]
        if series == "dt":
            a1.loglog([r["dt"] for r in sel], y, marker=marker, label=f"{name} ({fit})")
        else:
            what = "h, Δt = 0.25 ms" if series == "h" else "h and Δt ∝ h"
            a2.loglog([3.0 / r["nx"] for r in sel], y, marker=marker,
                      ls={"h": "--", "both": "-"}[series], label=f"{name}, {model}: {what} ({fit})")
    a1.set(xlabel="time step Δt [s] (14 × 4 cells, StVK)", title="vs time step")
    a2.set(xlabel="cell length h = 3 m / n_x", title="vs mesh")
    for ax in (a1, a2):
        ax.set_ylabel("total-energy fluctuation (max − min) / energy scale")
        ax.grid(alpha=0.3, which="both")
    a1.legend(fontsize=7)
    a2.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    harness.save(fig, path)


def main(argv=None):
    args = harness.parser(__doc__, device=False, quick="fewer refinements",
                          out="docs").parse_args(argv)
    quiet()
    rows, slopes = study(args.quick)
    print(TABLE.header())
    for r in rows:
        print(TABLE.line(r))
    for (name, model, series), s in slopes.items():
        text = f"{s:.2f}" if np.isfinite(s) else "none: triangles invert (min det F <= 0)"
        print(f"fitted slope, {name}, {model}, {WHAT[series]}: {text}")
    harness.write_csv(args.out / "energy.csv", rows)
    for name in SCENES:
        plot_energies(name, args.out / f"energy_{name}.png")
    plot_fluctuation(rows, slopes, args.out / "energy_fluctuation.png")
    print(f"wrote {args.out}/energy.csv, energy_*.png")
    return rows, slopes


if __name__ == "__main__":
    main()
