"""The reference cantilever of the speed–accuracy study (``pareto.py``; docs/pareto.md#problems):
its scene, one candidate's timed run, its error against another run [m] and the Pareto front."""

import functools
import math
import time

import numpy as np

import harness

LENGTH, HEIGHT = 10.0, 1.0  # m
YOUNG, POISSON, DENSITY = 5.0e7, 0.3, 100.0  # Pa, 1, kg/m³
GRAVITY, TRACTION, DURATION = 9.81, 2000.0, 1.5  # m/s², Pa, s
OUTPUT = 0.01  # s between recorded probe values (every candidate's output times are on this grid)
PROBE = (LENGTH, -0.5 * HEIGHT)
LOADS = ("gravity", "traction")
PROBLEMS = LOADS + ("csm3",)
EXPLICIT, IMPLICIT = ("symplectic_euler", "verlet", "rk4"), ("implicit_euler", "implicit_midpoint")
SCHEMES, PRECISIONS = ("triangle", "edge"), ("float32", "mixed", "float64")
REFERENCE_NY, REFERENCE_FACTOR, REFERENCE_SCHEME, REFERENCE_DIAGONAL = 32, 0.25, "edge", "right"
DIAGONAL = {"triangle": "alternate", "edge": "right"}  # each scheme's better pattern
TARGETS = (0.01, 0.003)  # relative errors whose cheapest configuration is named
BUDGET = {"cpu": 10.0, "cuda": 1.0}  # s: the wall-time targets per device kind
FRONT_RTOL = 0.01  # errors closer than 1% count as ties (below the reference's resolution)
LOAD_KEYS = {"gravity": {"gravity": {"acceleration": [0.0, -GRAVITY]}},
             "traction": {"traction": [{"side": "right", "value": [0.0, -TRACTION]}]}}


def make_scene(load: str, ny: int, method: str = "verlet", dt: float = 1e-4,
               precision: str = "float64", every: int = 1, duration: float = DURATION,
               scheme: str = "triangle", diagonal: str = "alternate"):
    """The cantilever under ``load`` on 5 ny × ny cells, step dt [s], duration [s]."""
    from warp_fvm import parse_scene

    return parse_scene({
        "name": f"pareto_{load}", "precision": precision, "scheme": {"strain": scheme},
        "mesh": {"length": LENGTH, "height": HEIGHT, "origin": [0.0, -0.5 * HEIGHT],
                 "cells": [5 * ny, ny], "diagonal": diagonal},
        "material": {"young": YOUNG, "poisson": POISSON, "density": DENSITY, "plane": "strain"},
        "time": {"dt": dt, "duration": duration, "output_every": every},
        "integrator": {"method": method}, "fixed": [{"side": "left"}],
        "probe": {"point": list(PROBE)}, **LOAD_KEYS[load]})


@functools.cache
def omega_max(ny: int, scheme: str = "triangle", diagonal: str = "alternate") -> float:
    """ω_max [rad/s] of the ny mesh at rest (the load does not enter), once per mesh."""
    from warp_fvm.io.scene_build import scene_omega_max

    return scene_omega_max(make_scene("traction", ny, scheme=scheme, diagonal=diagonal))


def limit(ny: int, method: str, scheme: str = "triangle", diagonal: str = "alternate") -> float:
    """Predicted critical step [s] of ``method`` (symplectic Euler's for an implicit one)."""
    from warp_fvm.core.stability import critical_dt

    return critical_dt(omega_max(ny, scheme, diagonal),
                       method if method in EXPLICIT else "symplectic_euler")


def choose_dt(target: float, explicit: bool, output: float = OUTPUT) -> tuple[float, int]:
    """(dt [s], steps per output frame) on the ``output`` grid: explicit, the largest output/n
    ≤ ``target``; implicit, the nearest output/n or, above ``output``, multiple of it."""
    if target >= output and not explicit:
        return max(1, round(target / output)) * output, 1
    n = math.ceil(output / target - 1e-9) if explicit else max(1, round(output / target))
    return output / n, n


def run_case(load: str, ny: int, method: str, dt: float, every: int, precision: str = "float64",
             device: str = "cpu", **scene) -> dict:
    """Run one candidate (``scene``: make_scene's duration, scheme, diagonal): probe displacement
    [m] at every output frame; ``wall`` [s]: ``Simulation.step`` after the first frame."""
    from warp_fvm import Simulation, SimulationFailure

    sim = Simulation(make_scene(load, ny, method, dt, precision, every, **scene), device)
    batch = harness.synced(lambda: sim.step(every), sim.device)
    times, u, wall, timed_steps, failure = [0.0], [(0.0, 0.0)], 0.0, 0, ""
    try:
        for k in range(max(1, round(sim.total_steps / every))):
            start = time.perf_counter()
            batch()
            if k > 0:  # the first frame compiles and captures the graph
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


def run_candidate(load: str, c: dict, device: str) -> dict:
    """``run_case`` of candidate c (keys scheme, diagonal, method, ny, factor, precision; dt =
    factor × the method's ``limit``, on the output grid), with its dt [s] added."""
    dt, every = choose_dt(c["factor"] * limit(c["ny"], c["method"], c["scheme"], c["diagonal"]),
                          c["method"] in EXPLICIT)
    return dict(run_case(load, c["ny"], c["method"], dt, every, c["precision"], device,
                         scheme=c["scheme"], diagonal=c["diagonal"]), dt=dt)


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


def run_error(run: dict, ref: dict) -> float:
    """``rms_error`` [m] of the ``run_case`` result run against the result ref."""
    return rms_error(run["times"], run["u"], ref["times"], ref["u"])


def pareto_front(cost, error, rtol: float = 0.0) -> np.ndarray:
    """Mask of the points that no other dominates (NaNs never on it): j dominates i when
    cost_j ≤ cost_i, error_j ≤ (1 + rtol) error_i and j is strictly cheaper or more accurate."""
    cost, error = np.asarray(cost, float), np.asarray(error, float)
    ok = np.isfinite(cost) & np.isfinite(error)
    c, e = cost[:, None], error[:, None]  # [i, j]: does j dominate i?
    better = ok & (cost <= c) & (error <= (1.0 + rtol) * e) & ((cost < c) | (error < e))
    return ok & ~better.any(axis=1)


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
    return min(ok, key=lambda r: r["cost"], default=None)


def first_period(t: np.ndarray, uy: np.ndarray) -> float:
    """Time between the first two minima of u_y (the first-mode period), NaN if fewer."""
    minima = [i for i in range(1, len(uy) - 1) if uy[i] < uy[i - 1] and uy[i] <= uy[i + 1]
              and uy[i] < 0.5 * uy.min()]
    return float(t[minima[1]] - t[minima[0]]) if len(minima) >= 2 else float("nan")


def budget(device: str) -> float:
    """The CSM3 wall-time target [s] of the device's kind."""
    return BUDGET["cuda" if str(device).startswith("cuda") else "cpu"]


def within_budget(rows: list[dict], device: str) -> list[dict]:
    """[The most accurate CSM3 row whose cost is within ``budget(device)``], or []."""
    ok = [r for r in rows if r["load"] == "csm3" and r["cost"] <= budget(device)
          and not r["failure"] and np.isfinite(r["relative_error"])]
    return [min(ok, key=lambda r: r["relative_error"])] if ok else []
