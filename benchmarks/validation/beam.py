"""A slender cantilever against beam theory: static tip deflection and first natural frequency
(docs/validation.md#3-a-slender-cantilever-against-beam-theory: the method and the limits).

L = 10 m, h = 0.5 m, plane strain, E = 1e5 Pa, ν = 0.3, ρ = 100 kg/m³, left end fixed, a traction
t = −1 Pa (y) on the right end (P = |t| h), tip (L, 0); float64, CPU. With E' = E/(1 − ν²),
G = E/(2(1 + ν)), I = h³/12, A = h, κ = 5/6:

    δ_T = P L³/(3 E' I) + P L/(κ G A)    (δ_A: the first term; δ_B = δ_A + 3 P L/(2 G A)),
    f_EB = (1.8751²/2π) √(E' I/(ρ A L⁴)),  f_T = f_EB [1 − ½ (r/L)² R (1 + E'/(κ G))],
    r² = I/A, R = L² ∫φ'²/∫φ² = 4.6478 (φ: the first clamped–free mode).

Mesh limits: Richardson in 1/n_y² over the three finest alternate meshes. Writes beam.csv, .png.
"""

import functools
import itertools
import sys
import time
from pathlib import Path

import numpy as np

from warp_fvm import OutputOptions, RunControl, Simulation, parse_scene, quiet, run_scene

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/, for harness.py
import harness  # noqa: E402
from convergence import critical_step  # noqa: E402

LENGTH, HEIGHT, YOUNG, POISSON, DENSITY, TRACTION = 10.0, 0.5, 1.0e5, 0.3, 100.0, -1.0
KAPPA, BETA1 = 5.0 / 6.0, 1.875104068711961
E_PLANE, SHEAR = YOUNG / (1.0 - POISSON**2), YOUNG / (2.0 * (1.0 + POISSON))  # E', G [Pa]
INERTIA, AREA, LOAD = HEIGHT**3 / 12.0, HEIGHT, abs(TRACTION) * HEIGHT  # per unit thickness
MODELS, SCHEMES, DIAGONALS = ("linear", "stvk"), ("triangle", "edge"), ("alternate", "right")
# scheme: (n_y of the alternate meshes, n_y of the right ones), n_x = 20 n_y
MESHES = {"triangle": ((4, 8, 10, 12, 16, 20), (4, 8, 12)), "edge": ((4, 8, 12), (4, 8, 12))}
QUICK = {"triangle": ((4, 8), (8,)), "edge": ((4,), (4,))}
PANELS = (  # (row key, theory key, its reference lines {label: theory key}, y label, title)
    ("deflection", "delta_t", {"δ_A (T&G, axis fixed at the wall)": "delta_eb",
                               "δ_B (T&G, section fixed at the wall)": "delta_b"},
     "tip deflection / δ_T", "static tip deflection (dynamic relaxation)"),
    ("frequency", "f_t", {"Euler–Bernoulli f_EB": "f_eb"}, "first frequency / f_T",
     "first natural frequency (undamped, fitted)"))
TABLE = harness.Table(  # the row keys, their console widths and formats
    ("scheme", -8, ""), ("model", -7, ""), ("diagonal", -9, ""), ("nx", 4, ""), ("ny", 3, ""),
    ("triangles", 9, ""), ("dt", 9, ".3g"), ("static_steps", 12, ""), ("deflection", 10, ".6f"),
    ("deflection_error", 16, ".2%"), ("frequency", 9, ".6f"), ("frequency_error", 15, ".2%"),
    ("wall_s", 6, ".0f"))


def mode_ratio() -> float:
    """R = L² ∫φ'²/∫φ² of the first Euler–Bernoulli clamped–free mode (quadrature)."""
    b = BETA1
    s = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
    x = np.linspace(0.0, 1.0, 20001)
    phi = np.cosh(b * x) - np.cos(b * x) - s * (np.sinh(b * x) - np.sin(b * x))
    dphi = b * (np.sinh(b * x) + np.sin(b * x) - s * (np.cosh(b * x) - np.cos(b * x)))
    return float(np.trapezoid(dphi**2, x) / np.trapezoid(phi**2, x))


def theory() -> dict:
    """Deflections [m] and frequencies [Hz] of the formulas in the module docstring."""
    e, g, i, a, p = E_PLANE, SHEAR, INERTIA, AREA, LOAD
    d_a = p * LENGTH**3 / (3 * e * i)
    f_eb = BETA1**2 / (2 * np.pi) * np.sqrt(e * i / (DENSITY * a * LENGTH**4))
    f_t = f_eb * (1 - 0.5 * (i / a / LENGTH**2) * mode_ratio() * (1 + e / (KAPPA * g)))
    return {"delta_eb": d_a, "delta_t": d_a + p * LENGTH / (KAPPA * g * a),
            "delta_b": d_a + 1.5 * p * LENGTH / (g * a), "f_eb": f_eb, "f_t": f_t}


def timoshenko_fe_frequency(n: int = 400) -> float:
    """First frequency [Hz] of a 1D Timoshenko cantilever (E', κ = 5/6, rotary inertia): linear
    elements with one-point shear integration, consistent mass; converges to f_T's exact value."""
    le, dofs = LENGTH / n, 2 * (n + 1)  # (w, θ) per node
    K, M = np.zeros((dofs, dofs)), np.zeros((dofs, dofs))
    B = np.array([-1 / le, -0.5, 1 / le, -0.5])  # shear strain γ = w' − θ at the midpoint
    kb = E_PLANE * INERTIA / le * np.outer([0, 1, 0, -1], [0, 1, 0, -1])
    m1 = le / 6 * np.array([[2.0, 1.0], [1.0, 2.0]])
    for el in range(n):
        idx = np.arange(2 * el, 2 * el + 4)
        K[np.ix_(idx, idx)] += kb + KAPPA * SHEAR * AREA * le * np.outer(B, B)
        M[np.ix_(idx[::2], idx[::2])] += DENSITY * AREA * m1
        M[np.ix_(idx[1::2], idx[1::2])] += DENSITY * INERTIA * m1
    Li = np.linalg.inv(np.linalg.cholesky(M[2:, 2:]))  # node 0 clamped
    return float(np.sqrt(np.linalg.eigvalsh(Li @ K[2:, 2:] @ Li.T)[0]) / (2 * np.pi))


def beam_scene(cells, diagonal="alternate", model="linear", dt=1e-3, duration=1.0,
               damping=None, tolerance=1e-5, scheme="triangle") -> dict:
    """The beam on n_x × n_y ``cells``, step dt [s]; with ``damping`` c [1/s], until static."""
    scene = {"name": "slender_beam", "precision": "float64", "scheme": {"strain": scheme},
             "mesh": {"shape": "rectangle", "length": LENGTH, "height": HEIGHT,
                      "origin": [0.0, -HEIGHT / 2], "cells": list(cells), "diagonal": diagonal},
             "material": {"model": model, "young": YOUNG, "poisson": POISSON,
                          "density": DENSITY, "plane": "strain"},
             "time": {"dt": dt, "duration": duration, "output_every": 500},
             "fixed": [{"side": "left"}], "probe": {"point": [LENGTH, 0.0]},
             "traction": [{"side": "right", "value": [0.0, TRACTION]}]}
    if damping is not None:
        scene["damping"] = {"mass": damping}
        scene["time"].update(until_static=True, static_tolerance=tolerance)
    return scene


@functools.cache
def stable_dt(cells, diagonal, model, scheme="triangle") -> float:
    """0.9 × the predicted critical step 2/ω_max of the mesh and scheme [s]."""
    return 0.9 * critical_step(beam_scene(cells, diagonal, model, scheme=scheme))


def static_deflection(cells, diagonal="alternate", model="linear", tolerance=1e-5,
                      scheme="triangle"):
    """Tip deflection u_y [m] at rest by dynamic relaxation, and the number of steps taken."""
    c = 2 * (2 * np.pi * theory()["f_t"])  # critical damping of the first mode
    scene = beam_scene(cells, diagonal, model, stable_dt(cells, diagonal, model, scheme), 400.0,
                       c, tolerance, scheme)
    result = run_scene(parse_scene(scene), "cpu", None, outputs=OutputOptions(usd=False),
                       control=RunControl(keep_frames=False))
    if not result.at_rest:
        raise RuntimeError(f"{cells} {diagonal} {model} {scheme}: not at rest after "
                           f"{result.steps} steps")
    return result.frames[-1].probe_uy, result.steps


def fit_frequency(t: np.ndarray, u: np.ndarray, guess: float) -> tuple[float, float]:
    """(f, a): least-squares fit of u ≈ a + b cos 2πft + c sin 2πft, f within ±25 % of guess."""
    def misfit(f):
        w = 2 * np.pi * f
        basis = np.column_stack([np.ones_like(t), np.cos(w * t), np.sin(w * t)])
        coef, *_ = np.linalg.lstsq(basis, u, rcond=None)
        return float(np.sum((basis @ coef - u) ** 2)), coef[0]

    grid = np.linspace(0.75 * guess, 1.25 * guess, 201)
    k = int(np.argmin([misfit(f)[0] for f in grid]))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    for _ in range(60):  # golden-section refinement
        m1, m2 = hi - 0.618 * (hi - lo), lo + 0.618 * (hi - lo)
        lo, hi = (lo, m2) if misfit(m1)[0] < misfit(m2)[0] else (m1, hi)
    f = 0.5 * (lo + hi)
    return f, misfit(f)[1]


def natural_frequency(cells, diagonal="alternate", model="linear", periods=3.0,
                      samples_per_period=100, scheme="triangle"):
    """First frequency [Hz] from the undamped tip history after a sudden constant load, the fitted
    mean tip deflection [m], and the (t, u_y) history."""
    guess, dt = theory()["f_t"], stable_dt(cells, diagonal, model, scheme)
    every = max(1, int(round(1.0 / (guess * samples_per_period * dt))))
    scene = beam_scene(cells, diagonal, model, dt, 2 * periods / guess, scheme=scheme)
    sim, t, u = Simulation(parse_scene(scene), "cpu"), [0.0], [0.0]
    while t[-1] < periods / guess:
        sim.step(every)
        frame = sim.diagnostics()
        t.append(frame.time)
        u.append(frame.probe_uy)
    t, u = np.array(t), np.array(u)
    return *fit_frequency(t, u, guess), (t, u)


def plot(rows, th, limits, path):
    """Deflection and frequency over the meshes, as ratios to theory and as errors (log-log)."""
    fig, axes = harness.figure(1, 3, figsize=(15, 4.8))
    colours = {pair: f"C{i}" for i, pair in enumerate(itertools.product(SCHEMES, DIAGONALS))}
    for (model, marker, ls), ((scheme, diagonal), color) in itertools.product(
            (("linear", "o", "-"), ("stvk", "x", ":")), colours.items()):
        sel = [r for r in rows if (r["model"], r["scheme"], r["diagonal"]) ==
               (model, scheme, diagonal)]
        if not sel:
            continue
        ny = np.array([r["ny"] for r in sel])
        for ax, (key, ref, *_), m, style in zip(axes, PANELS, "os", ("-", "--")):
            y = np.array([r[key] / th[ref] for r in sel])
            ax.plot(ny, y, marker=marker, color=color, ls=ls,
                    label=f"{scheme}, {model}, {diagonal}")
            if model == "linear":  # the third panel: the errors
                axes[2].loglog(ny, 100 * np.abs(y - 1), marker=m, color=color, ls=style,
                               label=f"{key}, {scheme}, {diagonal}")
    ny = np.array([4, 20])
    axes[2].loglog(ny, 12.6 * (ny / 4.0) ** -2, "k:", lw=0.8, label="slope −2")
    axes[2].axhline(1.0, color="0.5", lw=0.8)
    for i, (ax, (_, ref, lines, name, title)) in enumerate(zip(axes, PANELS)):
        ax.axhspan(0.99, 1.01, color="0.9", label="±1 %")
        ax.axhline(1.0, color="k", lw=0.8)
        for (label, key), ls in zip(lines.items(), ("--", "-.")):
            ax.axhline(th[key] / th[ref], color="0.4", ls=ls, lw=0.8, label=label)
        if ("triangle", "linear") in limits:
            ax.axhline(limits["triangle", "linear"][i], color="k", ls=":", lw=1.2,
                       label="mesh limit (Richardson, triangle, linear)")
        ax.set(ylabel=name, title=title)
    axes[2].set_title("|error| against δ_T and f_T [%] (linear)")
    axes[2].set_xticks([4, 8, 12, 16, 20], ["4", "8", "12", "16", "20"])
    axes[2].minorticks_off()
    for ax in axes:
        ax.legend(fontsize=6)
        ax.set_xlabel("cells through the height n_y (n_x = 20 n_y)")
        ax.grid(alpha=0.3, which="both")
    fig.suptitle(f"Cantilever L/h = {LENGTH / HEIGHT:.0f}, plane strain, end traction "
                 f"{abs(TRACTION):g} Pa, float64")
    harness.save(fig, path)


def richardson(ny, values):
    """Limit of values ≈ v∞ + C/n_y² (least squares over the given meshes)."""
    basis = np.column_stack([np.ones(len(ny)), 1.0 / np.asarray(ny, float) ** 2])
    return float(np.linalg.lstsq(basis, np.asarray(values), rcond=None)[0][0])


def beam_row(scheme, model, diagonal, ny, th) -> dict:
    """Static deflection and first frequency on 20 n_y × n_y cells, their errors, the wall time."""
    start, nx = time.perf_counter(), 20 * ny
    uy, steps = static_deflection((nx, ny), diagonal, model, scheme=scheme)
    f, mean, _ = natural_frequency((nx, ny), diagonal, model, scheme=scheme)
    row = {"scheme": scheme, "model": model, "diagonal": diagonal, "nx": nx, "ny": ny,
           "triangles": 2 * nx * ny, "dt": stable_dt((nx, ny), diagonal, model, scheme),
           "static_steps": steps, "deflection": -uy, "frequency": f,
           "mean_of_vibration": -mean, "wall_s": time.perf_counter() - start,
           "deflection_error": -uy / th["delta_t"] - 1, "frequency_error": f / th["f_t"] - 1}
    print(TABLE.line(row), flush=True)
    return row


def main(argv=None):
    args = harness.parser(__doc__, device=False, quick="coarse meshes only (about a minute)",
                          out="docs").parse_args(argv)
    quiet()
    th, f_fe = theory(), timoshenko_fe_frequency()
    print(", ".join(f"{key} = {value:.6g}" for key, value in th.items()) + " [m, Hz]; 1D "
          f"Timoshenko FE: f = {f_fe:.6g} Hz ({f_fe / th['f_t'] - 1:+.4%} against f_t)")
    print(TABLE.header())
    plan, groups = QUICK if args.quick else MESHES, list(itertools.product(SCHEMES, MODELS))
    rows = [beam_row(scheme, model, diagonal, ny, th) for scheme, model in groups
            for diagonal, nys in zip(DIAGONALS, plan[scheme]) for ny in nys]
    limits = {}
    for scheme, model in groups:
        sel = [r for r in rows if (r["scheme"], r["model"], r["diagonal"]) ==
               (scheme, model, "alternate")][-3:]
        if len(sel) == 3:
            ny = [r["ny"] for r in sel]
            d, f = (richardson(ny, [r[key] for r in sel]) / th[ref] for key, ref, *_ in PANELS)
            limits[scheme, model] = (d, f)
            print(f"{scheme} {model}: mesh limit (Richardson in 1/n_y², alternate n_y = "
                  f"{ny}): δ∞/δ_T − 1 = {d - 1:+.2%}, f∞/f_T − 1 = {f - 1:+.2%}")
    harness.write_csv(args.out / "beam.csv", rows)
    plot(rows, th, limits, args.out / "beam.png")
    print(f"wrote {args.out / 'beam.csv'}, {args.out / 'beam.png'}")
    return rows


if __name__ == "__main__":
    main()
