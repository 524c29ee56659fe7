"""The chart and the page of the speed–accuracy study (``pareto.py``): pareto.png and pareto.md
(or the device's STEM.png and STEM.md), every number taken from the rows and notes."""

import itertools
from pathlib import Path

import numpy as np

import harness
import pareto_problem as P

MARKERS = {"symplectic_euler": "o", "verlet": "s", "rk4": "^", "implicit_euler": "D",
           "implicit_midpoint": "v"}
FILL = {("edge", "right"): "full", ("edge", "alternate"): "left",
        ("triangle", "alternate"): "none", ("triangle", "right"): "none"}
TITLES = {"gravity": "cantilever, self-weight", "traction": "cantilever, end traction",
          "csm3": "CSM3 (Turek & Hron), against the paper"}


def prose(text: str) -> str:
    """A paragraph of Markdown, wrapped in the source, on one line."""
    return " ".join(text.split())


def plot(rows, notes, path: Path, device: str):
    """STEM.png: relative error [%] against cost, one panel per problem, and the fronts."""
    from matplotlib.lines import Line2D

    meshes = sorted({r["ny"] for r in rows})
    colours = {ny: f"C{i}" for i, ny in enumerate(meshes)}
    fig, axes = harness.figure(1, 3, figsize=(17, 5.2))
    for ax, load in zip(axes, P.PROBLEMS):
        sel = [r for r in rows if r["load"] == load and np.isfinite(r["relative_error"])]
        for r in sel:
            ax.plot(r["cost"], 100 * r["relative_error"], marker=MARKERS[r["method"]], ls="",
                    ms=6.5 if r["precision"] != "float32" else 4.5, color=colours[r["ny"]],
                    mew=1.1, fillstyle=FILL[r["scheme"], r["diagonal"]], zorder=3)
        front = sorted((r for r in sel if r["pareto"]), key=lambda r: r["cost"])
        ax.step([r["cost"] for r in front], [100 * r["relative_error"] for r in front],
                where="post", color="k", lw=1.2, ls="--", zorder=2)
        for target in P.TARGETS:
            ax.axhline(100 * target, color="0.4", lw=0.8, ls="-.")
        if load in P.LOADS:
            n = notes[load]
            level = 100 * n["ref_error"] / n["peak"]
            ax.axhline(level, color="grey", lw=0.8, ls=":")
            ax.text(0.02, level * 1.08, "estimated error of the reference "
                    f"({notes['reference_scheme']}, ny = {notes['reference_ny']})",
                    color="grey", fontsize=7, transform=ax.get_yaxis_transform())
            ax.set(xlabel="wall time per simulated second [s/s]",
                   ylabel="RMS probe displacement error / peak |u| [%]")
            ax.set_title(f"{TITLES[load]}: peak |u| = {n['peak']:.3f} m ({device})", fontsize=10)
        else:
            budget = P.budget(device)
            ax.axvline(budget, color="r", lw=0.8, ls=":")
            ax.text(budget, 0.98, f" {budget:g} s", color="r", fontsize=7, va="top",
                    transform=ax.get_xaxis_transform())
            ax.set(xlabel="wall time of the run, release to one whole period [s]",
                   ylabel="max(|amplitude|, |frequency| error) of u_y(A) [%]")
            ax.set_title(f"{TITLES[load]} ({device})", fontsize=10)
        ax.set(xscale="log", yscale="log")
        ax.grid(True, which="both", alpha=0.25)
    kinds = [k for k in FILL if any((r["scheme"], r["diagonal"]) == k for r in rows)]
    handles = [Line2D([], [], marker=m, ls="", color="grey", label=k) for k, m in MARKERS.items()]
    handles += [Line2D([], [], marker="o", ls="", color=colours[ny], label=f"ny = {ny}")
                for ny in meshes]
    handles += [Line2D([], [], marker="o", ls="", fillstyle=FILL[k], color="k",
                       label=f"{k[0]} strain, {k[1]}") for k in kinds]
    handles += [Line2D([], [], color="k", ls="--", label="Pareto front"),
                Line2D([], [], color="0.4", ls="-.", label="1 %, 0.3 %")]
    fig.legend(handles=handles, loc="lower center", ncol=8, fontsize=8, frameon=False)
    harness.save(fig, path, dpi=110, rect=(0, 0.1, 1, 1))


def _config(r: dict, sep: str = " | ") -> str:
    return sep.join((r["scheme"], f"{r['cells']} {r['diagonal']}", r["method"], r["precision"],
                     f"{r['dt']:.3e}", f"{r['dt_over_limit']:.2f}"))


def _cost(r: dict) -> str:
    best, unit = r.get("best_cost", float("nan")), "s" if r["load"] == "csm3" else "s/s"
    if best == best:  # re-timed
        return f"{best:.3g} {unit} (best of {int(r['best_of'])}; first {r['cost']:.3g})"
    return f"{r['cost']:.3g} {unit}"


def _error(r: dict) -> str:
    return f"{100 * r['relative_error']:.3g} %" + (
        f" (amplitude {100 * r['uy_amplitude_error']:+.2f} %, frequency "
        f"{100 * r['frequency_error']:+.2f} %)" if r["load"] == "csm3" else "")


def target_lines(rows, device: str) -> list[str]:
    """The table of the cheapest configuration per problem and target, and the CSM3 verdict."""
    lines = ["| problem | target | scheme | cells | integrator | precision | dt [s] | dt / limit | "
             "cost | error |", "|---|---|---|---|---|---|---|---|---|---|"]
    for load, t in itertools.product(P.PROBLEMS, P.TARGETS):
        ok = [x for x in rows if x["load"] == load and np.isfinite(x["relative_error"])]
        best = min(ok, key=lambda x: x["relative_error"], default=None)
        miss = f"{best['scheme']} {best['cells']} {best['diagonal']}, {_error(best)}" if best \
            else "–"
        r = P.cheapest(rows, load, t)
        text = f"{_config(r)} | {_cost(r)} | {_error(r)}" if r else \
            f"not reached | | | | | | | best: {miss}"
        lines.append(f"| {load} | {100 * t:g} % | {text} |")
    budget = P.budget(device)
    met = [r for r in rows if r["load"] == "csm3" and abs(r["uy_amplitude_error"]) <= 0.003
           and abs(r["frequency_error"]) <= 0.005 and not r["failure"]]
    r = min(met, key=lambda x: x["cost"], default=None)
    verdict = "**not met** by any candidate." if r is None else (
        f"**{'met' if r['cost'] <= budget else 'reached only above the budget'}** by "
        f"{_config(r, ', ')} in {_cost(r)}.")
    text = ("CSM3 target (amplitude within 0.3 %, frequency within 0.5 % of the paper, "
            f"≤ {budget:g} s here): {verdict}")
    for r in P.within_budget(rows, device):
        text += (f" The most accurate run within {budget:g} s: {_config(r, ', ')}, {_cost(r)}, "
                 f"error {_error(r)}.")
    return lines + ["", text]


def write_md(rows, notes, path: Path, stem: str, command: str, device: str, quick: bool):
    """STEM.md, the page of the study."""
    ny, half, h = notes["reference_ny"], notes["reference_ny"] // 2, harness.header(device)
    machine = h["device_name"] if h["device"].startswith("cuda") else \
        f"{h['cpu']}, {h['cores']} cores (shared)"
    lines = ["# Speed–accuracy chart", "", f"Regenerate (this page, `{stem}.csv`, `{stem}.png`):",
             "", "```sh", command, "```", "",
             f"Device `{device}`: {machine}. Whole study: {notes['runtime_s'] / 60:.1f} min"
             f"{' (--quick)' if quick else ''}. " + prose(CPU if device == "cpu" else GPU), "",
             "## Cheapest configuration by target", "", prose(RELATIVE_ERROR), ""]
    lines += target_lines(rows, device) + ["", "## Problems", "", prose(f"""Clamped cantilever
        L = {P.LENGTH:g} m, h = {P.HEIGHT:g} m, E = {P.YOUNG:g} Pa, ν = {P.POISSON}, ρ =
        {P.DENSITY:g} kg/m³, plane strain, StVK, from rest; (a) gravity {P.GRAVITY} m/s², (b) a
        constant downward end traction of {P.TRACTION:g} Pa; T = {P.DURATION} s; probe at the
        bottom-right corner {P.PROBE}. Meshes ny × 5ny cells (2:1 cells, two triangles each):
        the triangle strain on alternate diagonals, the edge strain on right ones (each scheme's
        better pattern; the edge strain also on alternate ones up to ny = 8). Error: RMS over
        output times (every 0.01 s) of the probe displacement distance |u − u_ref| [m]; the
        reference is velocity Verlet, float64, the {notes['reference_scheme']} scheme on ny =
        {ny} {notes['reference_diagonal']} diagonals at {P.REFERENCE_FACTOR} ×
        its critical step. Cost: `Simulation.step` only (first frame excluded, synchronised per
        batch, no outputs)."""), "", prose(CSM3), "",
        f"| load | peak |u_ref| [m] | first period [s] | ref dt [s] | ny={half} vs ref (RMS) [m] | "
        f"dt × 2 at ny={half} (RMS) [m] | observed order | estimated reference error [m] | "
        "relative |", "|---|---|---|---|---|---|---|---|---|"]
    for load in P.LOADS:
        n = notes[load]
        lines.append(f"| {load} | {n['peak']:.4f} | {n['period']:.2f} | {n['ref_dt']:.3e} | "
                     f"{n['mesh_check']:.2e} | {n['dt_check']:.2e} | {n['order']:.2f} | "
                     f"{n['ref_error']:.1e} | {n['ref_error'] / n['peak']:.1e} |")
    lines += ["", f"![error against cost]({stem}.png)", "", prose(f"""Markers: integrator
        (small: float32); colour: cells through the height or thickness (ny); filled: edge
        strain on right diagonals, half-filled: edge strain on alternate diagonals, hollow:
        triangle strain (alternate diagonals on the cantilever, right ones on CSM3); dashed: the
        Pareto front (a point is dominated by one no costlier with an error at most
        {P.FRONT_RTOL:.0%} larger and better in one of the two); dash-dotted: 1 % and 0.3 %;
        dotted: the estimated error of the reference, d / (r − 1) with d the RMS difference of
        the two finest references and r the ratio of successive differences (errors near it are
        not resolved); red: the CSM3 time budget."""), "", "## Pareto front", ""]
    for load in P.PROBLEMS:
        lines += [f"### {load}", "", "| scheme | method | precision | cells | dt [s] | "
                  "dt / limit | cost | relative error |", "|---|---|---|---|---|---|---|---|"]
        front = sorted((r for r in rows if r["load"] == load and r["pareto"]),
                       key=lambda r: r["cost"])
        lines += [f"| {r['scheme']} | {r['method']} | {r['precision']} | {r['cells']} "
                  f"{r['diagonal']} | {r['dt']:.3e} | {r['dt_over_limit']:.2f} | "
                  f"{r['cost']:.3e} | {r['relative_error']:.2e} |" for r in front]
        failed = [f"Failed: {r['scheme']} {r['method']} {r['precision']} {r['cells']} dt "
                  f"{r['dt']:.3e}: {r['failure']}" for r in rows
                  if r["load"] == load and r["failure"]]
        lines += [""] + failed + ([""] if failed else [])
    lines += by_mesh(rows) + ["", "## Candidates", "", prose(CANDIDATES), "", prose(CAVEATS), ""]
    path.write_text("\n".join(lines))


def by_mesh(rows) -> list[str]:
    """The page's "By mesh" section: the spread of the explicit errors per problem, scheme and
    mesh, the cheapest explicit point there and the implicit ones."""
    lines = ["## By mesh", "", prose(BY_MESH), "", "| problem | scheme | cells | explicit "
             "relative error (min–max) | cheapest explicit | implicit: dt / SE limit → error, "
             "cost |", "|---|---|---|---|---|---|"]
    spreads = []
    meshes = sorted({r["cells"] for r in rows}, key=lambda c: [int(v) for v in c.split("x")][::-1])
    for load, (scheme, diagonal), cells in itertools.product(P.PROBLEMS, FILL, meshes):
        sel = [r for r in rows if (r["load"], r["scheme"], r["diagonal"], r["cells"]) ==
               (load, scheme, diagonal, cells) and np.isfinite(r["relative_error"])]
        if not (ex := [r for r in sel if r["method"] in P.EXPLICIT]):
            continue
        errs = [r["relative_error"] for r in ex]
        spreads.append((max(errs) - min(errs)) / min(errs))
        best = min(ex, key=lambda r: r["cost"])
        imp = "; ".join(f"{r['method'].replace('implicit_', '')} {r['dt_over_se_limit']:.1f} → "
                        f"{r['relative_error']:.2e}, {r['cost']:.2g}"
                        for r in sorted(sel, key=lambda r: (r["method"], r["dt"]))
                        if r["method"] in P.IMPLICIT)
        lines.append(f"| {load} | {scheme} | {cells} {diagonal} | {min(errs):.3e} – "
                     f"{max(errs):.3e} | {best['method']} {best['precision']} "
                     f"{best['dt_over_limit']:.2f}× limit: {best['cost']:.2e} | {imp or '–'} |")
    if spreads:
        lines += ["", prose(f"""At each mesh and scheme the explicit errors agree to within
            {max(spreads):.1e} (relative): at steps bounded by stability the time-stepping error
            is far below the spatial one, so the mesh and the scheme set the accuracy, and dt,
            integrator and precision only the cost (float32 round-off included).""")]
    return lines


# The page's fixed paragraphs (``prose`` puts each on one line).
CPU = """Timings on the shared 2-core development VM are noisy (other jobs share the cores; expect
up to 2× between runs); errors are deterministic. The same study on a GPU: `--device cuda` writes
`pareto_<gpu>.*` (on an H100: [pareto_h100.md](pareto_h100.md))."""
GPU = """Each output frame is one graph launch plus a synchronisation, so the smallest meshes are
launch-bound."""
RELATIVE_ERROR = """Relative error: the reference cantilever's RMS probe error over its peak |u|;
CSM3's max(|amplitude error|, |frequency error|) of u_y(A) against the paper. Cost: wall seconds
per simulated second (cantilever), wall seconds of the run (CSM3); the named configurations were
re-timed and the best run is given."""
CSM3 = """CSM3: `benchmarks/validation/csm3_problem.py` and
[validation.md](validation.md#6-turek--hrons-csm3): from release to the end of the first whole
period, the estimator's mean, amplitude and frequency; cost = the wall time of that run (stepping,
probe reads every 1 ms, failure checks)."""
BY_MESH = """Explicit relative errors at one mesh and scheme across integrators, dt factors and
precisions, and the cheapest explicit point there; implicit points (float64) beside them."""
CANDIDATES = """Cantilever, both strain schemes: explicit (symplectic_euler, verlet, rk4) at dt =
0.9, 0.5, 0.25 × each method's predicted critical step (rounded down so that 0.01 s is a whole
number of steps) in float32, mixed and float64 on ny = 1, 2, 4; 0.9 and 0.5 on ny = 8; on ny = 16
symplectic Euler and Verlet in float32 and mixed and rk4 in mixed, at 0.9; the edge strain on
alternate diagonals, ny = 1 … 8, symplectic Euler in float32 and mixed at 0.9. Implicit
(implicit_euler, implicit_midpoint; Newton, one launch at a time): float64, triangles on ny = 1 at
2, 8, 32 × and ny = 2 at 32 × the symplectic-Euler limit, the edge scheme on ny = 4 at 32 ×. CSM3:
`benchmarks/pareto.py` (edge meshes 70 × 4 … 280 × 16, triangle meshes 70 × 4, 140 × 8, 280 × 16;
symplectic Euler and Verlet, float32 and mixed, 0.9 × the limit; rk4, float64 and 0.5 × on two
meshes)."""
CAVEATS = """Caveats: the implicit points sit on coarse meshes, where the spatial error dwarfs
their time error, so they show mostly their cost (a Python-driven Newton loop). CSM3's error is
measured against the paper, whose own answer moves by more than 0.3 % with its time step
(validation.md, section 6): the 0.3 % column tells which runs land near the published numbers, not
which are converged. `--quick` uses ny = 1, 2, a ny = 8 reference and three CSM3 runs: a smoke
test, not a result."""
