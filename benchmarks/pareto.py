"""Speed–accuracy chart: error against wall time for every strain scheme, mesh, integrator,
precision and dt, on a reference cantilever and on Turek & Hron's CSM3.

    python benchmarks/pareto.py [--device cpu|cuda] [--quick] [--out docs] [--replot]

Reference problem: a slender cantilever, L = 10 m, h = 1 m (L/h = 10), clamped on its left end,
E = 5e7 Pa, ν = 0.3, ρ = 100 kg/m³, plane strain, StVK, starting at rest, under (a) self-weight
(g = 9.81 m/s²) or (b) a constant downward traction of 2000 Pa on its right end (no gravity),
simulated for T = 1.5 s (about two periods of the first bending mode, ≈ 0.85 s). The probe is
the bottom-right corner (10, −0.5), a vertex of every mesh. (E = 1e5 Pa, the repository's usual
value, would sag about 150 m under self-weight at this size, with a first period near 20 s.)

Meshes: ny = 1, 2, 4, 8, 16 cells through the height and nx = 5 ny along the length (cells 2:1),
each split into two triangles; strain ``triangle`` on ``alternate`` diagonals (its better
pattern: union-jack cells lock less) and ``edge`` on ``right`` diagonals (its better pattern;
``alternate`` too on ny ≤ 8, for comparison).

Error: the RMS over the output times (every 0.01 s, t > 0) of |u_probe − u_ref|, the Euclidean
distance of the probe displacement from a reference, relative to the reference's peak |u|: the
reference is velocity Verlet, float64, the edge scheme on ny = 32 right-diagonal cells (160 × 32,
10,240 triangles) at a quarter of its critical step. Its error is estimated from the next-coarser
references (ny = 16 and 8, same scheme and dt factor; ``study``) and, for dt, ny = 16 at half
the critical step.

Cost: wall seconds per simulated second of ``Simulation.step(output_every)`` alone, the device
synchronised after each batch; the first frame (kernel compilation, graph capture) is stepped
before the clock starts and the diagnostics between batches are not timed. No files are written
by the runs.

CSM3 (``pareto_csm3.py``): error = max(|amplitude error|, |frequency error|) of u_y(A) against
the paper, cost = the wall time of the run from release to the end of the first whole period.

The cheapest configuration reaching 1 % and 0.3 % on each problem is re-timed (best of
``--repeats``). Writes OUT/STEM.csv, STEM.json (reference checks), STEM.png and STEM.md, with
STEM = ``pareto`` on the CPU and ``pareto_<gpu>`` on a GPU (``pareto_h100`` on an H100);
--replot redraws the PNG and the page from the CSV and JSON.
"""

from __future__ import annotations

import csv
import json
import math
import time
from pathlib import Path

import numpy as np

import common
import pareto_report

LENGTH, HEIGHT = 10.0, 1.0
YOUNG, POISSON, DENSITY = 5.0e7, 0.3, 100.0
GRAVITY = 9.81
TRACTION = 2000.0
DURATION = 1.5
OUTPUT = 0.01  # s between recorded probe values (every candidate's output times are on this grid)
PROBE = (LENGTH, -0.5 * HEIGHT)
LOADS = ("gravity", "traction")
PROBLEMS = LOADS + ("csm3",)
EXPLICIT = ("symplectic_euler", "verlet", "rk4")
IMPLICIT = ("implicit_euler", "implicit_midpoint")
SCHEMES = ("triangle", "edge")
PRECISIONS = ("float32", "mixed", "float64")
REFERENCE_NY, REFERENCE_FACTOR, REFERENCE_SCHEME, REFERENCE_DIAGONAL = 32, 0.25, "edge", "right"
DIAGONAL = {"triangle": "alternate", "edge": "right"}  # each scheme's better pattern
TARGETS = (0.01, 0.003)  # relative errors whose cheapest configuration is named

_OMEGA: dict[tuple[int, str, str], float] = {}


def make_scene(load: str, ny: int, method: str = "verlet", dt: float = 1e-4,
               precision: str = "float64", every: int = 1, duration: float = DURATION,
               scheme: str = "triangle", diagonal: str = "alternate"):
    from warp_fvm import parse_scene

    d = {"name": f"pareto_{load}", "precision": precision, "scheme": {"strain": scheme},
         "mesh": {"length": LENGTH, "height": HEIGHT, "origin": [0.0, -0.5 * HEIGHT],
                  "cells": [5 * ny, ny], "diagonal": diagonal},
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


def omega_max(ny: int, scheme: str = "triangle", diagonal: str = "alternate") -> float:
    """ω_max [rad/s] of the ny mesh at rest (power iteration; the load does not enter)."""
    from warp_fvm.io.scene_build import scene_omega_max

    key = (ny, scheme, diagonal)
    if key not in _OMEGA:
        _OMEGA[key] = scene_omega_max(make_scene("traction", ny, scheme=scheme,
                                                 diagonal=diagonal))
    return _OMEGA[key]


def limit(ny: int, method: str, scheme: str = "triangle", diagonal: str = "alternate") -> float:
    """Predicted critical step [s] of an explicit method (the symplectic-Euler one for
    implicit)."""
    from warp_fvm.core.stability import critical_dt

    return critical_dt(omega_max(ny, scheme, diagonal),
                       method if method in EXPLICIT else "symplectic_euler")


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
             device: str = "cpu", duration: float = DURATION, scheme: str = "triangle",
             diagonal: str = "alternate") -> dict:
    """Run one candidate: probe displacement at every output frame, timed stepping."""
    from warp_fvm import Simulation, SimulationFailure

    sc = make_scene(load, ny, method, dt, precision, every, duration, scheme, diagonal)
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
    """Set row["pareto"] per problem (cost: the row's ``cost``; tolerance FRONT_RTOL)."""
    for load in PROBLEMS:
        sel = [r for r in rows if r["load"] == load]
        mask = pareto_front([r["cost"] for r in sel], [r["relative_error"] for r in sel],
                            FRONT_RTOL)
        for r, m in zip(sel, mask):
            r["pareto"] = bool(m)


def cheapest(rows: list[dict], load: str, target: float) -> dict | None:
    """The cheapest row of ``load`` whose relative error is at most ``target`` (None if none)."""
    ok = [r for r in rows if r["load"] == load and r["relative_error"] <= target
          and not r["failure"]]
    return min(ok, key=lambda r: r["cost"]) if ok else None


def candidates(quick: bool) -> list[dict]:
    """Every (scheme, diagonal, integrator, mesh, dt factor, precision) of the study (per load
    case)."""
    out = []
    for scheme in SCHEMES:
        for ny in ((1, 2) if quick else (1, 2, 4, 8, 16)):
            if ny <= 4 or quick:  # cheap meshes: every explicit combination
                plan = [(m, f, p) for m in EXPLICIT for f in ((0.9, 0.25) if quick else
                                                              (0.9, 0.5, 0.25))
                        for p in PRECISIONS]
            elif ny == 8:
                plan = [(m, f, p) for m in EXPLICIT for f in (0.9, 0.5) for p in PRECISIONS]
            else:  # ny = 16: seconds to tens of seconds each; the cheapest kinds only
                plan = [(m, 0.9, p) for m in ("symplectic_euler", "verlet")
                        for p in ("float32", "mixed")] + [("rk4", 0.9, "mixed")]
            out += [dict(scheme=scheme, diagonal=DIAGONAL[scheme], method=m, ny=ny, factor=f,
                         precision=p) for m, f, p in plan]
    # The edge scheme on the other pattern, for comparison: the two cheapest kinds.
    out += [dict(scheme="edge", diagonal="alternate", method=m, ny=ny, factor=0.9, precision=p)
            for ny in ((1, 2) if quick else (1, 2, 4, 8))
            for m, p in (("symplectic_euler", "mixed"), ("symplectic_euler", "float32"))]
    # Implicit: one launch at a time, Newton with a host convergence check: about 0.07–0.2 s a
    # step on the 2-core CPU, so float64 only, large steps, and few meshes.
    implicit = {"triangle": [(1, 32)] if quick else [(1, 2), (1, 8), (1, 32), (2, 32)],
                "edge": [] if quick else [(4, 32)]}
    for scheme, plan in implicit.items():
        for method in IMPLICIT:
            out += [dict(scheme=scheme, diagonal=DIAGONAL[scheme], method=method, ny=ny,
                         factor=f, precision="float64") for ny, f in plan]
    return out


def reference(load: str, ny: int, factor: float, device: str, scheme: str = REFERENCE_SCHEME,
              diagonal: str = REFERENCE_DIAGONAL) -> dict:
    dt, every = choose_dt(factor * limit(ny, "verlet", scheme, diagonal), True)
    r = run_case(load, ny, "verlet", dt, every, "float64", device, scheme=scheme,
                 diagonal=diagonal)
    r["dt"] = dt
    return r


def candidate_row(load: str, c: dict, device: str, ref: tuple, peak: float) -> dict:
    """Run candidate c and return its CSV row (error against the reference history ref)."""
    explicit = c["method"] in EXPLICIT
    kind = (c["scheme"], c["diagonal"])
    dt, every = choose_dt(c["factor"] * limit(c["ny"], c["method"], *kind), explicit)
    r = run_case(load, c["ny"], c["method"], dt, every, c["precision"], device,
                 scheme=c["scheme"], diagonal=c["diagonal"])
    err = rms_error(r["times"], r["u"], *ref) if not r["failure"] else float("nan")
    cost = r["wall"] / r["simulated"] if r["simulated"] > 0 else float("nan")
    return dict(load=load, device=device, scheme=c["scheme"], diagonal=c["diagonal"],
                method=c["method"], precision=c["precision"], ny=c["ny"],
                cells=f"{5 * c['ny']}x{c['ny']}", triangles=r["triangles"], dt=dt,
                dt_over_limit=dt / limit(c["ny"], c["method"], *kind),
                dt_over_se_limit=dt / limit(c["ny"], "symplectic_euler", *kind),
                steps=r["timed_steps"], wall_s=r["wall"], wall_per_simulated_s=cost, cost=cost,
                rms_error_m=err, relative_error=err / peak, newton_per_step=r["newton_per_step"],
                failure=r["failure"], factor=c["factor"])


def study(device: str, quick: bool, log=print) -> tuple[list[dict], dict]:
    ref_ny = 8 if quick else REFERENCE_NY
    notes = {"reference_ny": ref_ny, "reference_scheme": REFERENCE_SCHEME,
             "reference_diagonal": REFERENCE_DIAGONAL}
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
        log(f"[{load}] reference {REFERENCE_SCHEME} {REFERENCE_DIAGONAL} ny={ref_ny} "
            f"dt={ref['dt']:.3e}: peak |u| "
            f"{peak:.4f} m, ny={ref_ny // 2} differs by {mesh_check:.2e} m RMS, dt×2 at "
            f"ny={ref_ny // 2} by {notes[load]['dt_check']:.2e} m, observed order {order:.2f}, "
            f"reference error ≈ {notes[load]['ref_error']:.1e} m "
            f"({notes[load]['ref_wall']:.0f} s)")
        for c in candidates(quick):
            row = candidate_row(load, c, device, (rt, ru), peak)
            rows.append(row)
            log(f"  {c['scheme']:8s} {c['diagonal']:9s} {c['method']:17s} ny={c['ny']} "
                f"{c['precision']:7s} "
                f"dt={row['dt']:.3e} ({row['dt_over_limit']:.2f}× limit): relative error "
                f"{row['relative_error']:.2e}, {row['cost']:.3e} s/s {row['failure']}")
        notes[load]["ref_times"], notes[load]["ref_u"] = rt.tolist(), ru.tolist()
    return rows, notes


def retime(rows: list[dict], notes: dict, device: str, repeats: int, log=print) -> None:
    """Re-run the cheapest row of each problem and target ``repeats`` − 1 more times and set its
    ``best_cost`` to the least cost seen (``best_wall_s`` the matching wall time)."""
    import pareto_csm3

    named = {id(r): r for load in PROBLEMS for t in TARGETS
             if (r := cheapest(rows, load, t)) is not None}
    named.update({id(r): r for r in pareto_csm3.within_budget(rows, device)})
    for r in named.values():
        costs, walls = [r["cost"]], [r["wall_s"]]
        for _ in range(repeats - 1):
            if r["load"] == "csm3":
                again = pareto_csm3.rerun(r, device)
            else:
                c = dict(scheme=r["scheme"], diagonal=r["diagonal"], method=r["method"],
                         ny=r["ny"], factor=r["factor"], precision=r["precision"])
                n = notes[r["load"]]
                again = candidate_row(r["load"], c, device,
                                      (np.array(n["ref_times"]), np.array(n["ref_u"])),
                                      n["peak"])
            costs.append(again["cost"])
            walls.append(again["wall_s"])
        r["best_cost"], r["best_wall_s"], r["best_of"] = min(costs), min(walls), len(costs)
        log(f"re-timed {r['load']} {r['scheme']} {r['cells']} {r['method']} {r['precision']}: "
            f"cost {', '.join(f'{c:.3g}' for c in costs)}")


def first_period(t: np.ndarray, uy: np.ndarray) -> float:
    """Time between the first two minima of u_y (the first-mode period), NaN if fewer."""
    minima = [i for i in range(1, len(uy) - 1) if uy[i] < uy[i - 1] and uy[i] <= uy[i + 1]
              and uy[i] < 0.5 * uy.min()]
    return float(t[minima[1]] - t[minima[0]]) if len(minima) >= 2 else float("nan")


COLUMNS = ("load", "device", "scheme", "diagonal", "method", "precision", "ny", "cells",
           "triangles", "dt",
           "factor", "dt_over_limit", "dt_over_se_limit", "steps", "wall_s",
           "wall_per_simulated_s", "cost", "rms_error_m", "relative_error", "uy_amplitude_error",
           "frequency_error", "uy_mean_error", "newton_per_step", "pareto", "best_cost",
           "best_wall_s", "best_of", "failure")
INTS = ("ny", "triangles", "steps")


def read_results(out: Path, stem: str) -> tuple[list[dict], dict]:
    """The rows of OUT/STEM.csv (typed) and the notes of OUT/STEM.json."""
    rows = []
    with open(out / f"{stem}.csv") as fh:
        for r in csv.DictReader(fh):
            for k in COLUMNS:
                if k in INTS:
                    r[k] = int(r[k])
                elif k not in ("load", "device", "scheme", "diagonal", "method", "precision",
                               "cells", "pareto", "failure"):
                    r[k] = float(r[k]) if r.get(k) not in (None, "") else float("nan")
            rows.append(r)
    mark_front(rows)  # recomputed, so that a change of FRONT_RTOL needs no rerun
    return rows, json.loads((out / f"{stem}.json").read_text())


def main(argv=None):
    p = common.parser(__doc__, quick="fewer candidates (smoke test, a few minutes)", out="docs")
    p.add_argument("--replot", action="store_true",
                   help="redraw STEM.png and STEM.md from OUT/STEM.csv and OUT/STEM.json")
    p.add_argument("--repeats", type=int, default=3,
                   help="timed runs of each named cheapest configuration (best is reported)")
    p.add_argument("--stem", help="file name stem (default pareto, pareto_<gpu> on a GPU)")
    a = p.parse_args(argv)
    device = common.init_device(a.device)
    stem = a.stem or "pareto" + common.device_tag(device)
    out = a.out
    out.mkdir(parents=True, exist_ok=True)
    if a.replot:
        rows, notes = read_results(out, stem)
        runtime = notes["runtime_s"]
    else:
        import pareto_csm3

        start = time.perf_counter()
        rows, notes = study(a.device, a.quick)
        rows += pareto_csm3.study(a.device, a.quick)
        mark_front(rows)
        retime(rows, notes, a.device, a.repeats)
        for load in LOADS:  # the histories were kept for the re-timing only
            notes[load].pop("ref_times"), notes[load].pop("ref_u")
        runtime = notes["runtime_s"] = time.perf_counter() - start
        (out / f"{stem}.json").write_text(json.dumps(notes, indent=1))
    common.write_csv(out / f"{stem}.csv", rows, COLUMNS)  # with the front (re)computed
    pareto_report.plot(rows, notes, out / f"{stem}.png", a.device)
    command = "python benchmarks/pareto.py" + (f" --device {a.device}" if a.device != "cpu"
                                               else "") + (" --quick" if a.quick else "") + \
        (f" --out {a.out}" if str(a.out) != "docs" else "")
    pareto_report.write_md(rows, notes, out / f"{stem}.md", stem, command, a.device, runtime,
                           a.quick)
    print(f"wrote {out}/{stem}.csv, {stem}.png, {stem}.md in {runtime:.0f} s")


if __name__ == "__main__":
    main()
