"""Speed–accuracy chart (docs/pareto.md): error against cost of every strain scheme, mesh,
integrator, precision and dt on a reference cantilever (``pareto_problem.py``; cost [s/s]: wall
time per simulated second) and on Turek & Hron's CSM3 (``validation/csm3_problem.run``; cost [s]:
the run's wall time); the cheapest configuration per target is re-timed. Writes OUT/STEM.csv,
.json (reference checks), .png and .md; STEM: pareto, on a GPU pareto_<gpu>."""

import functools
import math
import sys
import time

import numpy as np

import harness
import pareto_problem as P
import pareto_report

sys.path.insert(0, str(harness.HERE / "validation"))
import csm3_problem  # noqa: E402
from csm3_problem import Config  # noqa: E402

# CSM3 candidates (``csm3_candidates``): the meshes of each strain scheme
EDGE_MESHES = ((70, 4), (70, 6), (100, 6), (70, 8), (100, 8), (140, 8), (100, 10), (140, 10),
               (140, 12), (200, 12), (280, 16))
TRIANGLE_MESHES = ((70, 4), (140, 8), (280, 16))
WIDE = ((100, 8), (140, 8))  # meshes that also get rk4, float64 and a smaller step
LARGE = 4000  # triangles above which only the two cheapest kinds run
KEYS = ("scheme", "diagonal", "method", "ny", "factor", "precision")  # of a candidate
COLUMNS = """load device scheme diagonal method precision ny cells triangles dt factor dt_over_limit
    dt_over_se_limit steps wall_s wall_per_simulated_s cost rms_error_m relative_error
    uy_amplitude_error frequency_error uy_mean_error newton_per_step pareto best_cost best_wall_s
    best_of failure""".split()
INTS = ("ny", "triangles", "steps")
TEXT = "load device scheme diagonal method precision cells pareto failure".split()
LINE = ("{load:8} {scheme:8} {diagonal:9} {cells:>6} {method:17} {precision:7} dt {dt:.3e} "
        "({dt_over_limit:.2f}× limit): relative error {relative_error:.3e}, cost {cost:.3e} "
        "{failure}")  # the console line of a row


def candidates(quick: bool) -> list[dict]:
    """Every cantilever candidate (per load): {KEYS: values}, factor = dt / the method's limit."""
    factors = {1: (0.9, 0.25), 2: (0.9, 0.25)} if quick else {
        1: (0.9, 0.5, 0.25), 2: (0.9, 0.5, 0.25), 4: (0.9, 0.5, 0.25), 8: (0.9, 0.5)}
    plans = {ny: [(m, f, p) for m in P.EXPLICIT for f in fs for p in P.PRECISIONS]
             for ny, fs in factors.items()}  # cheap meshes: every explicit combination
    if not quick:  # ny = 16: seconds to tens of seconds each; the cheapest kinds only
        plans[16] = [(m, 0.9, p) for m in ("symplectic_euler", "verlet")
                     for p in ("float32", "mixed")] + [("rk4", 0.9, "mixed")]
    out = [(s, P.DIAGONAL[s], m, ny, f, p) for s in P.SCHEMES for ny, plan in plans.items()
           for m, f, p in plan]
    # The edge scheme on the other pattern, for comparison: the two cheapest kinds.
    out += [("edge", "alternate", "symplectic_euler", ny, 0.9, p)
            for ny in ((1, 2) if quick else (1, 2, 4, 8)) for p in ("mixed", "float32")]
    # Implicit: one launch at a time, Newton with a host convergence check: about 0.07–0.2 s a
    # step on the 2-core CPU, so float64 only, large steps, and few meshes.
    implicit = {"triangle": [(1, 32)] if quick else [(1, 2), (1, 8), (1, 32), (2, 32)],
                "edge": [] if quick else [(4, 32)]}
    out += [(s, P.DIAGONAL[s], m, ny, f, "float64") for s, plan in implicit.items()
            for m in P.IMPLICIT for ny, f in plan]
    return [dict(zip(KEYS, c)) for c in out]


def candidate_row(load: str, c: dict, device: str, ref: dict, peak: float) -> dict:
    """Run candidate c: its CSV row (error against the run ref, relative to peak [m]) and
    ``rerun``, which runs it again."""
    r = P.run_candidate(load, c, device)
    dt, kind = r["dt"], (c["scheme"], c["diagonal"])
    err = P.run_error(r, ref) if not r["failure"] else float("nan")
    cost = r["wall"] / r["simulated"] if r["simulated"] > 0 else float("nan")
    return dict({k: c[k] for k in KEYS}, load=load, device=device, triangles=r["triangles"],
                cells=f"{5 * c['ny']}x{c['ny']}", dt=dt,
                dt_over_limit=dt / P.limit(c["ny"], c["method"], *kind),
                dt_over_se_limit=dt / P.limit(c["ny"], "symplectic_euler", *kind),
                steps=r["timed_steps"], wall_s=r["wall"], wall_per_simulated_s=cost, cost=cost,
                rms_error_m=err, relative_error=err / peak, newton_per_step=r["newton_per_step"],
                failure=r["failure"],
                rerun=functools.partial(candidate_row, load, c, device, ref, peak))


def study(device: str, quick: bool, log=print) -> tuple[list[dict], dict]:
    """The rows of every candidate of both problems and the notes (reference checks) of each
    load."""
    ny = 8 if quick else P.REFERENCE_NY
    notes = {"reference_ny": ny, "reference_scheme": P.REFERENCE_SCHEME,
             "reference_diagonal": P.REFERENCE_DIAGONAL}
    rows = []
    for load in P.LOADS:
        t0 = time.perf_counter()
        ref, coarse, coarse_dt, coarser = [P.run_candidate(load, dict(
            scheme=P.REFERENCE_SCHEME, diagonal=P.REFERENCE_DIAGONAL, method="verlet",
            ny=ny // k, factor=f * P.REFERENCE_FACTOR, precision="float64"), device)
            for k, f in ((1, 1), (2, 1), (2, 2), (4, 1))]
        mesh_check = P.run_error(coarse, ref)
        ratio = P.run_error(coarser, coarse) / mesh_check
        n = notes[load] = dict(
            peak=float(np.max(np.linalg.norm(ref["u"], axis=1))), ref_dt=ref["dt"],
            ref_failure=ref["failure"], mesh_check=mesh_check,
            order=math.log2(ratio) if ratio > 1 else float("nan"),
            ref_error=mesh_check / (ratio - 1) if ratio > 1 else float("nan"),
            dt_check=P.run_error(coarse_dt, coarse), ref_wall=time.perf_counter() - t0,
            period=P.first_period(ref["times"], ref["u"][:, 1]))
        log(f"[{load}] reference, ny = {ny}: " + ", ".join(
            f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v!r}" for k, v in n.items()))
        for c in candidates(quick):
            rows.append(r := candidate_row(load, c, device, ref, n["peak"]))
            log(LINE.format(**r))
    csm3_problem.warm_up(device)
    for c in csm3_candidates(quick):
        rows.append(r := csm3_row(c, device))
        log(LINE.format(**r))
    return rows, notes


def csm3_candidates(quick: bool) -> list[Config]:
    """The CSM3 runs: each mesh in the cheapest kinds, Verlet to LARGE triangles, more on WIDE."""
    if quick:
        return [Config(70, 4, "edge"), Config(70, 4, "edge", precision="float32"),
                Config(70, 4, "triangle")]
    out = []
    for scheme, meshes in (("edge", EDGE_MESHES), ("triangle", TRIANGLE_MESHES)):
        for nx, ny in meshes:
            kinds = [("symplectic_euler", "mixed", 0.9), ("symplectic_euler", "float32", 0.9)]
            if 2 * nx * ny <= LARGE:
                kinds.append(("verlet", "mixed", 0.9))
            if scheme == "edge" and (nx, ny) in WIDE:
                kinds += [("verlet", "float32", 0.9), ("rk4", "mixed", 0.9),
                          ("symplectic_euler", "float64", 0.9), ("symplectic_euler", "mixed", 0.5)]
            out += [Config(nx, ny, scheme, m, p, f) for m, p, f in kinds]
    return out


def csm3_row(c: Config, device: str) -> dict:
    """Run the CSM3 configuration c: its CSV row and ``rerun``, which runs it again."""
    r, nan = csm3_problem.run(c, device), float("nan")
    return dict({k: getattr(c, k) for k in KEYS}, load="csm3", device=device, cells=c.cells,
                **{k: r[k] for k in ("triangles", "dt", "dt_over_limit", "steps", "wall_s",
                                     "uy_amplitude_error", "frequency_error", "uy_mean_error",
                                     "failure")},
                wall_per_simulated_s=r["wall_s"] / r["simulated"] if r["simulated"] else nan,
                cost=r["wall_s"], relative_error=r["error"] if not r["failure"] else nan,
                **dict.fromkeys(("dt_over_se_limit", "rms_error_m", "newton_per_step"), nan),
                rerun=functools.partial(csm3_row, c, device))


def retime(rows: list[dict], device: str, repeats: int, log=print) -> None:
    """Run the cheapest row of each problem and target (and ``within_budget``'s) ``repeats`` − 1
    more times; set its ``best_cost`` and ``best_wall_s`` to the least seen, ``best_of``."""
    named = {id(r): r for load in P.PROBLEMS for t in P.TARGETS
             if (r := P.cheapest(rows, load, t)) is not None}
    named.update({id(r): r for r in P.within_budget(rows, device)})
    for r in named.values():
        again = [r["rerun"]() for _ in range(repeats - 1)]
        costs, walls = zip(*[(x["cost"], x["wall_s"]) for x in [r] + again])
        r["best_cost"], r["best_wall_s"], r["best_of"] = min(costs), min(walls), len(costs)
        log(f"re-timed, cost {', '.join(f'{c:.3g}' for c in costs)}: {LINE.format(**r)}")


def main(argv=None):
    p = harness.parser(__doc__, quick="fewer candidates (smoke test, a few minutes)", out="docs")
    p.add_argument("--replot", action="store_true",
                   help="redraw STEM.png and STEM.md from OUT/STEM.csv and OUT/STEM.json")
    p.add_argument("--repeats", type=int, default=3,
                   help="timed runs of each named cheapest configuration (best is reported)")
    p.add_argument("--stem", help="file name stem (default pareto, pareto_<gpu> on a GPU)")
    a = p.parse_args(argv)
    device = harness.init_device(a.device)
    stem, out = a.stem or "pareto" + harness.device_tag(device), a.out
    if a.replot:
        rows, notes = harness.read_csv(out / f"{stem}.csv"), harness.read_json(out / f"{stem}.json")
        for r in rows:  # typed
            r.update({k: int(r[k]) if k in INTS else float(r.get(k) or "nan")
                      for k in COLUMNS if k not in TEXT})
    else:
        start = time.perf_counter()
        rows, notes = study(a.device, a.quick)
        retime(rows, a.device, a.repeats)
        notes["runtime_s"] = time.perf_counter() - start
        harness.write_json(out / f"{stem}.json", notes, device=device)
    P.mark_front(rows)  # recomputed on --replot, so that a change of FRONT_RTOL needs no rerun
    harness.write_csv(out / f"{stem}.csv", rows, COLUMNS, device=device)
    pareto_report.plot(rows, notes, out / f"{stem}.png", a.device)
    flags = {f" --device {a.device}": a.device != "cpu", " --quick": a.quick,
             f" --out {a.out}": a.out.resolve() != harness.DOCS}
    command = "python benchmarks/pareto.py" + "".join(f for f, on in flags.items() if on)
    pareto_report.write_md(rows, notes, out / f"{stem}.md", stem, command, a.device, a.quick)
    print(f"wrote {out}/{stem}.csv, {stem}.png, {stem}.md in {notes['runtime_s']:.0f} s")


if __name__ == "__main__":
    main()
