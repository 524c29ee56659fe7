"""Speed–accuracy chart: probe-history error against wall time per simulated second.

    python benchmarks/pareto.py [--device cpu] [--quick] [--out docs]

Reference problem: a slender cantilever, L = 10 m, h = 1 m (L/h = 10), clamped on its left end,
E = 5e7 Pa, ν = 0.3, ρ = 100 kg/m³, plane strain, starting at rest, under (a) self-weight
(g = 9.81 m/s²) or (b) a constant downward traction of 2000 Pa on its right end (no gravity),
simulated for T = 1.5 s (about two periods of the first bending mode, ≈ 0.75 s). The probe is the
bottom-right corner (10, −0.5), a vertex of every mesh. (E = 1e5 Pa, the repository's usual
value, would sag about 150 m under self-weight at this size, with a first period near 20 s.)

Meshes: ny = 1, 2, 4, 8 cells through the height and nx = 5 ny along the length (cells 2:1),
each split into two triangles (``alternate`` diagonal).

Error: the RMS over the output times (every 0.01 s, t > 0) of |u_probe − u_ref|, the Euclidean
distance of the probe displacement from a reference: velocity Verlet, float64, ny = 32
(160 × 32 cells, 10,240 triangles) at a quarter of its critical step. Its convergence is checked
against the next-coarser reference (ny = 16, same dt factor) and, for dt, ny = 16 at half the
critical step.

Cost: wall seconds per simulated second of ``Simulation.step(output_every)`` alone, the device
synchronised after each batch; the first frame (kernel compilation, graph capture) is stepped
before the clock starts and the diagnostics between batches are not timed. No files are written
by the runs.

Writes OUT/pareto.csv, OUT/pareto.json (reference checks), OUT/pareto.png and OUT/pareto.md;
--replot redraws the PNG and the note from the CSV and JSON.
"""

from __future__ import annotations

import csv
import json
import math
import platform
import time
from pathlib import Path

import numpy as np

import common

LENGTH, HEIGHT = 10.0, 1.0
YOUNG, POISSON, DENSITY = 5.0e7, 0.3, 100.0
GRAVITY = 9.81
TRACTION = 2000.0
DURATION = 1.5
OUTPUT = 0.01  # s between recorded probe values (every candidate's output times are on this grid)
PROBE = (LENGTH, -0.5 * HEIGHT)
LOADS = ("gravity", "traction")
EXPLICIT = ("symplectic_euler", "verlet", "rk4")
IMPLICIT = ("implicit_euler", "implicit_midpoint")
REFERENCE_NY, REFERENCE_FACTOR = 32, 0.25

_OMEGA: dict[int, float] = {}


def make_scene(load: str, ny: int, method: str = "verlet", dt: float = 1e-4,
               precision: str = "float64", every: int = 1, duration: float = DURATION):
    from warp_fvm import parse_scene

    d = {"name": f"pareto_{load}", "precision": precision,
         "mesh": {"length": LENGTH, "height": HEIGHT, "origin": [0.0, -0.5 * HEIGHT],
                  "cells": [5 * ny, ny], "diagonal": "alternate"},
         "material": {"young": YOUNG, "poisson": POISSON, "density": DENSITY, "plane": "strain"},
         "time": {"dt": dt, "duration": duration, "output_every": every},
         "integrator": {"method": method},
         "fixed": [{"side": "left"}], "probe": {"point": list(PROBE)}}
    if load == "gravity":
        d["gravity"] = {"acceleration": [0.0, -GRAVITY]}
    elif load == "traction":
        d["traction"] = [{"side": "right", "value": [0.0, -TRACTION]}]
    else:
        raise ValueError(load)
    return parse_scene(d)


def omega_max(ny: int) -> float:
    """ω_max of the ny mesh at rest (power iteration; the load does not enter)."""
    from warp_fvm.io.scene_build import scene_omega_max

    if ny not in _OMEGA:
        _OMEGA[ny] = scene_omega_max(make_scene("traction", ny))
    return _OMEGA[ny]


def limit(ny: int, method: str) -> float:
    """Predicted critical step of an explicit method (the symplectic-Euler one for implicit)."""
    from warp_fvm.core.stability import critical_dt

    return critical_dt(omega_max(ny), method if method in EXPLICIT else "symplectic_euler")


def choose_dt(target: float, explicit: bool, output: float = OUTPUT) -> tuple[float, int]:
    """(dt, steps per output frame) with output times on the ``output`` grid.

    Explicit: the largest output/n not above ``target`` (stay under the stability factor).
    Implicit: the nearest output/n or, above ``output``, the nearest multiple of it."""
    if target >= output and not explicit:
        k = max(1, round(target / output))
        return k * output, 1
    n = math.ceil(output / target - 1e-9) if explicit else max(1, round(output / target))
    return output / n, n


def run_case(load: str, ny: int, method: str, dt: float, every: int, precision: str = "float64",
             device: str = "cpu", duration: float = DURATION) -> dict:
    """Run one candidate: probe displacement at every output frame, timed stepping."""
    from warp_fvm import Simulation, SimulationFailure

    sc = make_scene(load, ny, method, dt, precision, every, duration)
    sim = Simulation(sc, device)
    batch = common.synced(lambda: sim.step(every), sim.device)
    frames = max(1, round(sim.total_steps / every))
    times, u = [0.0], [(0.0, 0.0)]
    wall, timed_steps, failure = 0.0, 0, ""
    try:
        for k in range(frames):
            start = time.perf_counter()
            batch()
            if k > 0:  # the first frame compiles and captures the graph: not timed
                wall += time.perf_counter() - start
                timed_steps += every
            frame = sim.diagnostics()
            sim.check(frame)
            times.append(frame.time)
            u.append((frame.probe_ux, frame.probe_uy))
    except SimulationFailure as exc:
        failure = str(exc)[:100]
    stats = sim.solver.stats
    return dict(times=np.array(times), u=np.array(u, dtype=np.float64), wall=wall,
                timed_steps=timed_steps, simulated=timed_steps * dt, failure=failure,
                triangles=sim.model.triangle_count,
                newton_per_step=(stats.newton / max(stats.steps, 1)) if stats else float("nan"))


def rms_error(times: np.ndarray, u: np.ndarray, ref_times: np.ndarray, ref_u: np.ndarray,
              output: float = OUTPUT) -> float:
    """RMS over t > 0 of |u(t) − u_ref(t)| at common output times (indices on the output grid)."""
    index = {int(round(t / output)): i for i, t in enumerate(ref_times)}
    pairs = [(i, index[int(round(t / output))]) for i, t in enumerate(times)
             if t > 0.5 * output and int(round(t / output)) in index]
    if not pairs:
        return float("nan")
    a, b = np.array(pairs).T
    d = u[a] - ref_u[b]
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


FRONT_RTOL = 0.01  # errors closer than 1% count as ties (below the reference's resolution)


def pareto_front(cost, error, rtol: float = 0.0) -> np.ndarray:
    """Mask of the points that no other point dominates; NaNs are never on the front.

    j dominates i when cost_j ≤ cost_i and error_j ≤ (1 + rtol) error_i, and j is strictly
    cheaper or strictly more accurate (rtol = 0: the usual Pareto dominance; rtol > 0 treats
    errors within rtol as equal, so the cheaper of two such points wins)."""
    cost, error = np.asarray(cost, float), np.asarray(error, float)
    ok = np.isfinite(cost) & np.isfinite(error)
    front = ok.copy()
    for i in np.flatnonzero(ok):
        better = ok & (cost <= cost[i]) & (error <= (1.0 + rtol) * error[i]) & \
            ((cost < cost[i]) | (error < error[i]))
        front[i] = not better.any()
    return front


def mark_front(rows: list[dict]) -> None:
    """Set row["pareto"] per load case (tolerance FRONT_RTOL)."""
    for load in LOADS:
        sel = [r for r in rows if r["load"] == load]
        mask = pareto_front([r["wall_per_simulated_s"] for r in sel],
                            [r["rms_error_m"] for r in sel], FRONT_RTOL)
        for r, m in zip(sel, mask):
            r["pareto"] = bool(m)


def candidates(quick: bool) -> list[dict]:
    """Every (integrator, mesh, dt factor, precision) of the study (per load case)."""
    out = []
    meshes = (1, 2) if quick else (1, 2, 4, 8)
    factors = (0.9, 0.25) if quick else (0.9, 0.5, 0.25)
    for method in EXPLICIT:
        for ny in meshes:
            for f in factors:
                for precision in ("float32", "float64"):
                    out.append(dict(method=method, ny=ny, factor=f, precision=precision))
    # Implicit: one launch at a time, Newton with a host convergence check: about 0.07–0.2 s a
    # step on the 2-core CPU, so only the two smallest meshes, float64 only, and the smallest
    # dt factor only on ny = 1 (trimmed to fit the study's ~15 min budget).
    implicit = [(1, 32)] if quick else [(1, 2), (1, 8), (1, 32), (2, 32)]
    for method in IMPLICIT:
        for ny, f in implicit:
            out.append(dict(method=method, ny=ny, factor=f, precision="float64"))
    return out


def reference(load: str, ny: int, factor: float, device: str) -> dict:
    dt, every = choose_dt(factor * limit(ny, "verlet"), True)
    r = run_case(load, ny, "verlet", dt, every, "float64", device)
    r["dt"] = dt
    return r


def study(device: str, quick: bool, log=print) -> tuple[list[dict], dict]:
    ref_ny = 8 if quick else REFERENCE_NY
    notes = {"reference_ny": ref_ny}
    rows = []
    for load in LOADS:
        t0 = time.perf_counter()
        ref = reference(load, ref_ny, REFERENCE_FACTOR, device)
        coarse = reference(load, ref_ny // 2, REFERENCE_FACTOR, device)
        coarse_dt = reference(load, ref_ny // 2, 2 * REFERENCE_FACTOR, device)
        coarser = reference(load, ref_ny // 4, REFERENCE_FACTOR, device)
        rt, ru = ref["times"], ref["u"]
        mesh_check = rms_error(coarse["times"], coarse["u"], rt, ru)
        ratio = rms_error(coarser["times"], coarser["u"], coarse["times"], coarse["u"]) / mesh_check
        order = math.log2(ratio) if ratio > 1 else float("nan")
        peak = float(np.max(np.linalg.norm(ru, axis=1)))
        notes[load] = dict(
            peak=peak, ref_dt=ref["dt"], ref_failure=ref["failure"],
            mesh_check=mesh_check, order=order,
            ref_error=mesh_check / (ratio - 1) if ratio > 1 else float("nan"),
            dt_check=rms_error(coarse_dt["times"], coarse_dt["u"], coarse["times"], coarse["u"]),
            ref_wall=time.perf_counter() - t0,
            period=first_period(rt, ru[:, 1]))
        log(f"[{load}] reference ny={ref_ny} dt={ref['dt']:.3e}: peak |u| {peak:.4f} m, "
            f"ny={ref_ny // 2} differs by {notes[load]['mesh_check']:.2e} m RMS, "
            f"dt×2 at ny={ref_ny // 2} by {notes[load]['dt_check']:.2e} m, observed order "
            f"{order:.2f}, reference error ≈ {notes[load]['ref_error']:.1e} m "
            f"({notes[load]['ref_wall']:.0f} s)")
        for c in candidates(quick):
            explicit = c["method"] in EXPLICIT
            target = c["factor"] * limit(c["ny"], c["method"])
            dt, every = choose_dt(target, explicit)
            r = run_case(load, c["ny"], c["method"], dt, every, c["precision"], device)
            err = rms_error(r["times"], r["u"], rt, ru) if not r["failure"] else float("nan")
            cost = r["wall"] / r["simulated"] if r["simulated"] > 0 else float("nan")
            row = dict(load=load, device=device, method=c["method"], precision=c["precision"],
                       ny=c["ny"], cells=f"{5 * c['ny']}x{c['ny']}", triangles=r["triangles"],
                       dt=dt, dt_over_limit=dt / limit(c["ny"], c["method"]),
                       dt_over_se_limit=dt / limit(c["ny"], "symplectic_euler"),
                       steps=r["timed_steps"], wall_s=r["wall"],
                       wall_per_simulated_s=cost, rms_error_m=err, relative_error=err / peak,
                       newton_per_step=r["newton_per_step"], failure=r["failure"])
            rows.append(row)
            log(f"  {c['method']:17s} ny={c['ny']} {c['precision']} dt={dt:.3e} "
                f"({row['dt_over_limit']:.2f}× limit): err {err:.3e} m, "
                f"{cost:.3e} s/s {r['failure']}")
    mark_front(rows)
    return rows, notes


def first_period(t: np.ndarray, uy: np.ndarray) -> float:
    """Time between the first two minima of u_y (the first-mode period), NaN if fewer."""
    minima = [i for i in range(1, len(uy) - 1) if uy[i] < uy[i - 1] and uy[i] <= uy[i + 1]
              and uy[i] < 0.5 * uy.min()]
    return float(t[minima[1]] - t[minima[0]]) if len(minima) >= 2 else float("nan")


COLUMNS = ("load", "device", "method", "precision", "ny", "cells", "triangles", "dt",
           "dt_over_limit", "dt_over_se_limit", "steps", "wall_s", "wall_per_simulated_s",
           "rms_error_m", "relative_error", "newton_per_step", "pareto", "failure")
MARKERS = {"symplectic_euler": "o", "verlet": "s", "rk4": "^", "implicit_euler": "D",
           "implicit_midpoint": "v"}


def read_results(out: Path) -> tuple[list[dict], dict]:
    """The rows of OUT/pareto.csv (typed) and the notes of OUT/pareto.json."""
    rows = []
    with open(out / "pareto.csv") as fh:
        for r in csv.DictReader(fh):
            for k in ("ny", "triangles", "steps"):
                r[k] = int(r[k])
            for k in ("dt", "dt_over_limit", "dt_over_se_limit", "wall_s", "wall_per_simulated_s",
                      "rms_error_m", "relative_error", "newton_per_step"):
                r[k] = float(r[k])
            rows.append(r)
    mark_front(rows)  # recomputed, so that a change of FRONT_RTOL needs no rerun
    return rows, json.loads((out / "pareto.json").read_text())


def plot(rows, notes, path: Path, device: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    meshes = sorted({r["ny"] for r in rows})
    colours = {ny: f"C{i}" for i, ny in enumerate(meshes)}
    fig, axes = plt.subplots(1, 2, figsize=(12, 5), sharey=False)
    for ax, load in zip(axes, LOADS):
        sel = [r for r in rows if r["load"] == load and np.isfinite(r["rms_error_m"])]
        for r in sel:
            c = colours[r["ny"]]
            ax.scatter(r["wall_per_simulated_s"], r["rms_error_m"], marker=MARKERS[r["method"]],
                       s=46, edgecolors=c, linewidths=1.3,
                       facecolors=c if r["precision"] == "float64" else "none", zorder=3)
        front = sorted((r for r in sel if r["pareto"]), key=lambda r: r["wall_per_simulated_s"])
        if front:
            x = [r["wall_per_simulated_s"] for r in front]
            y = [r["rms_error_m"] for r in front]
            ax.step(x, y, where="post", color="k", lw=1.2, ls="--", zorder=2)
        n = notes[load]
        ax.axhline(n["ref_error"], color="grey", lw=0.8, ls=":")
        ax.text(0.02, n["ref_error"] * 1.05, f"estimated error of the reference "
                f"(ny = {notes['reference_ny']})", color="grey", fontsize=7, clip_on=True,
                transform=ax.get_yaxis_transform())
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time per simulated second [s/s]")
        ax.set_ylabel("RMS probe displacement error [m]")
        ax.set_title(f"{load}: peak |u| = {n['peak']:.3f} m, T = {DURATION} s ({device})")
        ax.grid(True, which="both", alpha=0.25)
    handles = [Line2D([], [], marker=m, ls="", color="grey", label=k) for k, m in MARKERS.items()]
    handles += [Line2D([], [], marker="o", ls="", color=colours[ny], label=f"ny = {ny}")
                for ny in meshes]
    handles += [Line2D([], [], marker="o", ls="", markerfacecolor="none", color="k",
                       label="float32"),
                Line2D([], [], marker="o", ls="", color="k", label="float64"),
                Line2D([], [], color="k", ls="--", label="Pareto front")]
    fig.legend(handles=handles, loc="lower center", ncol=6, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_md(rows, notes, path: Path, command: str, device: str, runtime: float, quick: bool):
    lines = ["# Speed–accuracy chart", "",
             "Regenerate (this page, `pareto.csv`, `pareto.png`):", "", "```sh", command, "```",
             "", f"Device `{device}`: {machine(device)}. "
             f"Whole study: {runtime / 60:.1f} min{' (--quick)' if quick else ''}. "
             + ("Timings on the shared 2-core development VM are noisy (other jobs share the "
                "cores; expect up to 2× between runs); errors are deterministic. The same study "
                "on an H100 is in [pareto_h100.md](pareto_h100.md)." if device == "cpu" else
                "Each frame (0.01 s) is one graph launch plus a synchronisation, so the smallest "
                "meshes are launch-bound: the CPU is faster there."), "",
             "## Problem", "",
             f"Clamped cantilever L = {LENGTH:g} m, h = {HEIGHT:g} m, E = {YOUNG:g} Pa, "
             f"ν = {POISSON}, ρ = {DENSITY:g} kg/m³, plane strain, StVK, from rest; (a) gravity "
             f"{GRAVITY} m/s², (b) a constant downward end traction of {TRACTION:g} Pa; "
             f"T = {DURATION} s; probe at the bottom-right corner {PROBE}. (E = 1e5 Pa would "
             "sag ~150 m under self-weight with a ~20 s first period at this size, so E is "
             "raised to give a small deflection and about two periods in T.) "
             "Meshes ny × 5ny cells (2:1 cells, two triangles each).", "",
             "Error: RMS over output times (every 0.01 s) of the probe displacement distance "
             f"|u − u_ref| [m]; the reference is velocity Verlet, float64, ny = "
             f"{notes['reference_ny']} at {REFERENCE_FACTOR} × its critical step. Cost: wall "
             "seconds per simulated second of `Simulation.step` only (first frame excluded, "
             "synchronised per batch, no outputs).", "",
             "| load | peak |u_ref| [m] | first period [s] | ref dt [s] | "
             f"ny={notes['reference_ny'] // 2} vs ref (RMS) [m] | dt × 2 at "
             f"ny={notes['reference_ny'] // 2} (RMS) [m] | observed order | estimated reference "
             "error [m] |", "|---|---|---|---|---|---|---|---|"]
    for load in LOADS:
        n = notes[load]
        lines.append(f"| {load} | {n['peak']:.4f} | {n['period']:.2f} | {n['ref_dt']:.3e} | "
                     f"{n['mesh_check']:.2e} | {n['dt_check']:.2e} | {n['order']:.2f} | "
                     f"{n['ref_error']:.1e} |")
    lines += ["", "![error against cost](pareto.png)", "",
              "Markers: integrator; colour: cells through the height (ny); hollow float32, "
              "filled float64; dashed: the Pareto front (a point is dominated by one no "
              f"costlier with an error at most {FRONT_RTOL:.0%} larger and better in one of the "
              "two: closer errors are ties, far below the reference's own error); dotted: the "
              "estimated error of the "
              "reference, d / (r − 1) with d the RMS difference of the two finest references and "
              "r the ratio of successive differences (ny/4 → ny/2 over ny/2 → ny; "
              "r = 2^order); "
              "errors near it are not resolved.", "",
              "## Pareto front", ""]
    for load in LOADS:
        lines += [f"### {load}", "", "| method | precision | cells | dt [s] | dt / limit | "
                  "s per simulated s | RMS error [m] | relative |",
                  "|---|---|---|---|---|---|---|---|"]
        front = sorted((r for r in rows if r["load"] == load and r["pareto"]),
                       key=lambda r: r["wall_per_simulated_s"])
        for r in front:
            lines.append(f"| {r['method']} | {r['precision']} | {r['cells']} | {r['dt']:.3e} | "
                         f"{r['dt_over_limit']:.2f} | {r['wall_per_simulated_s']:.3e} | "
                         f"{r['rms_error_m']:.3e} | {r['relative_error']:.2e} |")
        failed = [r for r in rows if r["load"] == load and r["failure"]]
        if failed:
            lines.append("")
            lines += [f"Failed: {r['method']} {r['precision']} {r['cells']} dt {r['dt']:.3e}: "
                      f"{r['failure']}" for r in failed]
        lines.append("")
    lines += ["## By mesh", "",
              "Explicit errors at one mesh across integrators, dt factors and precisions, and "
              "the cheapest explicit point there; implicit points (float64) beside them.", "",
              "| load | cells | explicit RMS error [m] (min–max) | cheapest explicit | "
              "implicit: dt / SE limit → error [m], s/s |", "|---|---|---|---|---|"]
    for load in LOADS:
        for ny in sorted({r["ny"] for r in rows}):
            ex = [r for r in rows if r["load"] == load and r["ny"] == ny
                  and r["method"] in EXPLICIT and np.isfinite(r["rms_error_m"])]
            im = [r for r in rows if r["load"] == load and r["ny"] == ny
                  and r["method"] in IMPLICIT and np.isfinite(r["rms_error_m"])]
            if not ex:
                continue
            errs = [r["rms_error_m"] for r in ex]
            best = min(ex, key=lambda r: r["wall_per_simulated_s"])
            imp = "; ".join(f"{r['method'].replace('implicit_', '')} {r['dt_over_se_limit']:.1f}"
                            f" → {r['rms_error_m']:.3e}, {r['wall_per_simulated_s']:.2g}"
                            for r in sorted(im, key=lambda r: (r["method"], r["dt"])))
            lines.append(f"| {load} | {5 * ny}x{ny} | {min(errs):.4e} – {max(errs):.4e} | "
                         f"{best['method']} {best['precision']} {best['dt_over_limit']:.2f}× "
                         f"limit: {best['wall_per_simulated_s']:.2e} s/s | {imp or '–'} |")
    spreads = []
    for load in LOADS:
        for ny in {r["ny"] for r in rows}:
            errs = [r["rms_error_m"] for r in rows if r["load"] == load and r["ny"] == ny
                    and r["method"] in EXPLICIT and np.isfinite(r["rms_error_m"])]
            if errs:
                spreads.append((max(errs) - min(errs)) / min(errs))
    if spreads:
        lines += ["", "At each mesh the explicit errors agree to within "
                  f"{max(spreads):.1e} (relative): at steps bounded by stability "
                  "(dt ≤ 2/ω_max, with ω_max many times the first-mode frequency) the "
                  "time-stepping error is far below the spatial one, "
                  "so the mesh sets the accuracy, and dt, integrator and precision only the cost "
                  "(float32 round-off included)."]
    lines += ["", "## Candidates", "",
              "Explicit (symplectic_euler, verlet, rk4): dt = 0.9, 0.5, 0.25 × each method's "
              "predicted critical step (rounded down so that 0.01 s is a whole number of steps), "
              "ny = 1, 2, 4, 8, float32 and float64. Implicit (implicit_euler, "
              "implicit_midpoint; Newton, one launch at a time, 0.07–0.2 s per step here): "
              "float64 only, ny = 1 at 2, 8, 32 × and ny = 2 at 32 × the symplectic-Euler limit "
              "(dt rounded to the output grid; `dt_over_se_limit` in the CSV gives the factor "
              "run). Trimmed from the full 2, 8, 32 × on ny = 1, 2 in float32 and float64 to fit "
              "a ~15 min study on this CPU.", "",
              "Caveats: the implicit points sit only on the two coarsest meshes, where the "
              "spatial error (linear triangles locking in bending) dwarfs their time error, so "
              "they show mostly their cost (Python-driven Newton, 2.7–35 s per simulated second "
              "here); implicit Euler's numerical damping happens to lower the RMS error there by "
              "up to 6%, which is no sign of accuracy. `--quick` uses ny = 1, 2, a ny = 8 "
              "reference and fewer dt factors: a smoke test, not a result.", ""]
    path.write_text("\n".join(lines))


def machine(device: str) -> str:
    if device.startswith("cuda"):
        import warp as wp

        return wp.get_device(device).name
    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os

    return f"{cpu}, {os.cpu_count()} cores (shared)"


def main(argv=None):
    p = common.parser(__doc__, quick="fewer candidates (smoke test, < 2 min)", out="docs")
    p.add_argument("--replot", action="store_true",
                   help="redraw pareto.png and pareto.md from OUT/pareto.csv and OUT/pareto.json")
    a = p.parse_args(argv)
    common.init_device(a.device)
    out = a.out
    out.mkdir(parents=True, exist_ok=True)
    if a.replot:
        rows, notes = read_results(out)
        runtime = notes["runtime_s"]
        common.write_csv(out / "pareto.csv", rows, COLUMNS)  # with the front recomputed
    else:
        start = time.perf_counter()
        rows, notes = study(a.device, a.quick)
        runtime = notes["runtime_s"] = time.perf_counter() - start
        common.write_csv(out / "pareto.csv", rows, COLUMNS)
        (out / "pareto.json").write_text(json.dumps(notes, indent=1))
    plot(rows, notes, out / "pareto.png", a.device)
    command = "python benchmarks/pareto.py" + (f" --device {a.device}" if a.device != "cpu"
                                               else "") + (" --quick" if a.quick else "") + \
        (f" --out {a.out}" if str(a.out) != "docs" else "")
    write_md(rows, notes, out / "pareto.md", command, a.device, runtime, a.quick)
    print(f"wrote {out}/pareto.csv, pareto.png, pareto.md in {runtime:.0f} s")


if __name__ == "__main__":
    main()
