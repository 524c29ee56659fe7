"""Observed orders of convergence in space (static probe displacements) and in time (symplectic
Euler on a fixed mesh); docs/validation.md#4-convergence-in-space-and-time discusses them.

Space: dynamic relaxation, linear material, float64, h halved; from three consecutive meshes
p = log₂ |u_4h − u_2h| / |u_2h − u_h|, errors against the Richardson limit
u∞ = u_h + (u_h − u_2h)/(2^p − 1) of the three finest (``plate``: a unit square clamped all round
under gravity; ``cantilever``: the seed's 3 m × 1.5 m beam, end traction −100 Pa). Time:
``cantilever_traction``, u_y at T = 0.25 s for dt = 1 ms halved five times, against
2u(Δt_r) − u(2Δt_r), Δt_r = 1 ms/512. Writes convergence.csv and .png into --out.
"""

import sys
from pathlib import Path

import numpy as np

from warp_fvm.core.stability import critical_dt
from warp_fvm.io.scene_build import scene_omega_max
from warp_fvm import Simulation, load_scene, parse_scene, quiet

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/, for harness.py
import harness  # noqa: E402

YOUNG, POISSON, DENSITY = 1.0e5, 0.3, 100.0
PROBLEMS = {
    # name: (length, height, base cells, fixed side, load, probe, damping c [1/s], diagonal)
    "plate": (1.0, 1.0, (1, 1), "boundary", {"gravity": {"acceleration": [0.0, -9.81]}},
              (0.5, 0.0), 250.0, "right"),
    "cantilever": (3.0, 1.5, (2, 1), "left",
                   {"traction": [{"side": "right", "value": [0.0, -100.0]}]},
                   (3.0, 0.0), 10.0, "alternate"),
}
SPACE_LEVELS = {"plate": (8, 16, 32, 64, 128, 256), "cantilever": (4, 8, 16, 32, 64, 128)}
QUICK_LEVELS = {"plate": (8, 16, 32, 64), "cantilever": (4, 8, 16, 32)}
SCHEMES = ("triangle", "edge")
# (problem, scheme, diagonal): the seed's two series on their full levels, every other
# scheme and diagonal one level short (the finest meshes take minutes on the CPU).
SERIES = [(problem, scheme, diagonal) for problem in PROBLEMS for scheme in SCHEMES
          for diagonal in ("right", "alternate")]
TIME_STEPS = tuple(1e-3 / 2**k for k in range(6))
T_END, DT_REF = 0.25, 1e-3 / 512
SPACE_TABLE = harness.Table(("n", 5, "d"), ("h", 9, ".5f"), ("steps", 7, "d"),
                            ("probe_uy", 14, ".9g"), ("error", 10, ".3e"), ("order", 6, ".2f"))
TIME_TABLE = harness.Table(("dt", 10, ".3e"), ("probe_uy", 14, ".9g"), ("error", 10, ".3e"),
                           ("order", 6, ".2f"))


def critical_step(scene: dict) -> float:
    """The predicted critical step 2/ω_max [s] of a scene given as a dict."""
    return critical_dt(scene_omega_max(parse_scene(scene)))


def samples(sim, steps: int, every: int):
    """The diagnostics of ``sim`` now and after each ``every`` steps, to ``steps`` steps in all."""
    while True:
        yield sim.diagnostics()
        if sim.step_count >= steps:
            return
        sim.step(min(every, steps - sim.step_count))


def static_scene(problem: str, n: int, dt: float = 1e-3, tolerance: float = 1e-7,
                 scheme: str = "triangle", diagonal: str | None = None) -> dict:
    """``problem`` on n × its base cells, relaxed with step dt [s] until static at tolerance."""
    length, height, base, fixed, load, probe, c, default = PROBLEMS[problem]
    return {"name": problem, "precision": "float64", "scheme": {"strain": scheme},
            "mesh": {"shape": "rectangle", "length": length, "height": height,
                     "origin": [0.0, -height / 2], "cells": [base[0] * n, base[1] * n],
                     "diagonal": diagonal or default},
            "material": {"model": "linear", "young": YOUNG, "poisson": POISSON,
                         "density": DENSITY},
            "time": {"dt": dt, "duration": 1e4 * dt, "until_static": True,
                     "static_tolerance": tolerance},
            "damping": {"mass": c}, "fixed": [{"side": fixed}], "probe": {"point": list(probe)},
            **load}


def orders(values) -> np.ndarray:
    """Observed orders log₂|v_{i} − v_{i+1}| / |v_{i+1} − v_{i+2}| of a sequence refined by 2."""
    d = np.abs(np.diff(np.asarray(values, dtype=float)))
    return np.log2(d[:-1] / d[1:])


def space_study(problem: str, levels, scheme: str = "triangle", diagonal: str | None = None,
                tolerance: float = 1e-7, check_every: int = 200) -> list[dict]:
    """Rows of the probe u_y [m] at rest on each level n (``diagonal`` default: the problem's), the
    Richardson limit of the last three, the error against it and the observed orders; step 0.8 ×
    the critical step, which scales as 1/n on these self-similar meshes (found on the coarsest)."""
    kind = dict(scheme=scheme, diagonal=diagonal or PROBLEMS[problem][7])
    n0, rows = levels[0], []
    crit0 = critical_step(static_scene(problem, n0, **kind))
    for n in levels:
        scene = static_scene(problem, n, 0.8 * crit0 * n0 / n, tolerance, **kind)
        sim, best, stalled = Simulation(parse_scene(scene), "cpu"), np.inf, 0
        while True:
            sim.step(check_every)
            if sim.at_rest(frame := sim.diagnostics(), tolerance):
                break
            r = sim.residual()
            best, stalled = (r, 0) if r < 0.5 * best else (best, stalled + 1)
            if stalled > 50:  # the float64 round-off floor of the residual is above the tolerance
                raise RuntimeError(f"{problem} n = {n}: residual stalls at {r:.2g} > {tolerance:g}")
        rows.append({"study": f"space:{problem}", **kind, "n": n,
                     "h": PROBLEMS[problem][1] / (PROBLEMS[problem][2][1] * n),
                     "steps": sim.step_count, "probe_uy": frame.probe_uy})
    u = [r["probe_uy"] for r in rows]
    limit = u[-1] + (u[-1] - u[-2]) / (2 ** orders(u[-3:])[0] - 1)  # Richardson, observed order
    for row, order in zip(rows, np.concatenate([[np.nan, np.nan], orders(u)])):
        row.update(reference=limit, error=abs(row["probe_uy"] - limit), order=order)
    return rows


def probe_at(scene_name: str, dt: float, t_end: float = T_END, scheme: str = "triangle") -> float:
    """Probe u_y [m] at t_end of a built-in scene run in float64 with step dt."""
    scene = load_scene(scene_name, ['precision="float64"', f"time.dt={dt!r}",
                                    f'scheme.strain="{scheme}"'])
    steps = int(round(t_end / dt))
    *_, last = samples(Simulation(scene, "cpu"), steps, max(1, steps // 10))
    return last.probe_uy


def time_study(steps=TIME_STEPS, dt_ref=DT_REF, t_end=T_END, scene="cantilever_traction",
               scheme="triangle"):
    """Probe u_y at t_end for each dt, its error against the Richardson reference, the orders."""
    ref = 2 * probe_at(scene, dt_ref, t_end, scheme) - probe_at(scene, 2 * dt_ref, t_end, scheme)
    rows = [{"study": f"time:{scene}", "scheme": scheme, "dt": dt,
             "probe_uy": probe_at(scene, dt, t_end, scheme), "reference": ref} for dt in steps]
    for i, row in enumerate(rows):
        row["error"] = abs(row["probe_uy"] - ref)
        row["order"] = np.nan if i == 0 else np.log2(rows[i - 1]["error"] / row["error"])
    return rows


def fitted_slope(x, y) -> float:
    """Slope of the least-squares line through (log x, log y)."""
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def show_table(table, rows: list[dict], title: str) -> None:
    """Print the title, the table's header and its columns (row keys) of each row."""
    print(f"{title}\n{table.header()}")
    for r in rows:
        print(table.line(r), flush=True)


def plot(space: dict, times: dict, path):
    """|u_h − u∞| against h per problem and series; the error against Δt per scheme."""
    fig, axes = harness.figure(1, 3, figsize=(16, 4.6))
    from matplotlib.ticker import NullFormatter

    for ax, problem in zip(axes, PROBLEMS):
        series = [(k[1:], rows) for k, rows in space.items() if k[0] == problem]
        for i, ((scheme, diagonal), rows) in enumerate(series):  # the order of SERIES
            h, e = (np.array([r[key] for r in rows[:-1]]) for key in ("h", "error"))
            ax.loglog(h[e > 0], e[e > 0], marker="o", color=f"C{i}",
                      label=f"{scheme}, {diagonal} (last order {rows[-1]['order']:.2f})")
        ax.loglog(h, e[-1] * (h / h[-1]) ** 2, "k:", lw=0.8)
        ax.set(xlabel="cell size h [m]", ylabel="|u_h − u∞| at the probe [m]",
               title=f"space: {problem} at rest (dotted: slope 2)")
    for (scheme, rows), marker in zip(times.items(), "os"):
        dt, e = (np.array([r[key] for r in rows]) for key in ("dt", "error"))
        axes[2].loglog(dt, e, marker=marker, ls="-",
                       label=f"cantilever_traction, {scheme} (slope {fitted_slope(dt, e):.2f})")
    axes[2].loglog(dt, e[-1] * dt / dt[-1], "k:", lw=0.8, label="slope 1")
    axes[2].set(xlabel="time step Δt [s]", ylabel=f"|u(T) − u_ref(T)|, T = {T_END} s [m]",
                title="time: symplectic Euler, fixed mesh")
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
        ax.xaxis.set_minor_formatter(NullFormatter())  # no crowded minor labels
    harness.save(fig, path)


def main(argv=None):
    args = harness.parser(__doc__, device=False, quick="fewer refinements (seconds)",
                          out="docs").parse_args(argv)
    quiet()
    space, times = {}, {}
    for problem, scheme, diagonal in SERIES:
        full = SPACE_LEVELS[problem]
        seed = scheme == "triangle" and diagonal == PROBLEMS[problem][7]
        levels = QUICK_LEVELS[problem] if args.quick else (full if seed else full[:-1])
        space[problem, scheme, diagonal] = rows = space_study(problem, levels, scheme, diagonal)
        show_table(SPACE_TABLE, rows, f"space, {problem}, {scheme}, {diagonal}: u∞ = "
                   f"{rows[0]['reference']:.9g} m (Richardson)")
    for scheme in SCHEMES:
        times[scheme] = rows = time_study(scheme=scheme)
        slope = fitted_slope(*([r[key] for r in rows] for key in ("dt", "error")))
        show_table(TIME_TABLE, rows, f"time, cantilever_traction, {scheme}, T = {T_END} s: "
                   f"u_ref = {rows[0]['reference']:.9g} m (Richardson), fitted slope {slope:.3f}")
    rows = [r for study in (space, times) for rs in study.values() for r in rs]
    harness.write_csv(args.out / "convergence.csv", rows, ["study", "scheme", "diagonal", "n",
                      "h", "dt", "steps", "probe_uy", "reference", "error", "order"])
    plot(space, times, args.out / "convergence.png")
    print(f"wrote {args.out / 'convergence.csv'}, {args.out / 'convergence.png'}")
    return space, times


if __name__ == "__main__":
    main()
