"""The reference cantilever of the speed–accuracy study (``pareto.py``): the problem, one
candidate's run, its error and the Pareto front (docs/pareto.md#problems states them in full).

A cantilever L = 10 m, h = 1 m clamped on its left end, E = 5e7 Pa, ν = 0.3, ρ = 100 kg/m³, plane
strain, StVK, from rest, under self-weight or a constant downward end traction of 2000 Pa, for
T = 1.5 s (about two periods); probe: the bottom-right corner. Meshes 5 ny × ny cells (ny = 1 …
16), ``triangle`` strain on alternate diagonals, ``edge`` on right ones. Error: the RMS over the
output times (every 0.01 s) of |u_probe − u_ref|, relative to the reference's peak |u|; the
reference is Verlet, float64, edge strain on 160 × 32 right-diagonal cells at a quarter of its
critical step. Cost: wall seconds per simulated second of ``Simulation.step(output_every)``
alone, synchronised per batch, the first frame (compilation, capture) not timed.
"""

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
EXPLICIT = ("symplectic_euler", "verlet", "rk4")
IMPLICIT = ("implicit_euler", "implicit_midpoint")
SCHEMES = ("triangle", "edge")
PRECISIONS = ("float32", "mixed", "float64")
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
    """ω_max [rad/s] of the ny mesh at rest (the load does not enter)."""
    from warp_fvm.io.scene_build import scene_omega_max

    return scene_omega_max(make_scene("traction", ny, scheme=scheme, diagonal=diagonal))


def limit(ny: int, method: str, scheme: str = "triangle", diagonal: str = "alternate") -> float:
    """Predicted critical step [s] of an explicit method (the symplectic-Euler one for
    implicit)."""
    from warp_fvm.core.stability import critical_dt

    return critical_dt(omega_max(ny, scheme, diagonal),
                       method if method in EXPLICIT else "symplectic_euler")


def choose_dt(target: float, explicit: bool, output: float = OUTPUT) -> tuple[float, int]:
    """(dt [s], steps per output frame) with output times on the ``output`` grid.

    Explicit: the largest output/n not above ``target`` (stay under the stability factor).
    Implicit: the nearest output/n or, above ``output``, the nearest multiple of it."""
    if target >= output and not explicit:
        return max(1, round(target / output)) * output, 1
    n = math.ceil(output / target - 1e-9) if explicit else max(1, round(output / target))
    return output / n, n


def run_case(load: str, ny: int, method: str, dt: float, every: int, precision: str = "float64",
             device: str = "cpu", duration: float = DURATION, scheme: str = "triangle",
             diagonal: str = "alternate") -> dict:
    """Run one candidate: probe displacement [m] at every output frame, timed stepping."""
    from warp_fvm import Simulation, SimulationFailure

    sim = Simulation(make_scene(load, ny, method, dt, precision, every, duration, scheme,
                                diagonal), device)
    batch = harness.synced(lambda: sim.step(every), sim.device)
    times, u = [0.0], [(0.0, 0.0)]
    wall, timed_steps, failure = 0.0, 0, ""
    try:
        for k in range(max(1, round(sim.total_steps / every))):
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


def run_candidate(load: str, c: dict, device: str) -> dict:
    """``run_case`` of candidate c (keys scheme, diagonal, method, ny, factor, precision; dt =
    factor × the method's ``limit``, on the output grid), with its dt [s] added."""
    kind = (c["scheme"], c["diagonal"])
    dt, every = choose_dt(c["factor"] * limit(c["ny"], c["method"], *kind),
                          c["method"] in EXPLICIT)
    r = run_case(load, c["ny"], c["method"], dt, every, c["precision"], device,
                 scheme=c["scheme"], diagonal=c["diagonal"])
    return dict(r, dt=dt)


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


def first_period(t: np.ndarray, uy: np.ndarray) -> float:
    """Time between the first two minima of u_y (the first-mode period), NaN if fewer."""
    minima = [i for i in range(1, len(uy) - 1) if uy[i] < uy[i - 1] and uy[i] <= uy[i + 1]
              and uy[i] < 0.5 * uy.min()]
    return float(t[minima[1]] - t[minima[0]]) if len(minima) >= 2 else float("nan")


def budget(device: str) -> float:
    """The CSM3 wall-time target [s] of the device's kind (``BUDGET``)."""
    return BUDGET["cuda" if str(device).startswith("cuda") else "cpu"]


def within_budget(rows: list[dict], device: str) -> list[dict]:
    """The most accurate CSM3 row whose cost is within ``budget(device)`` (a list of at most
    one)."""
    ok = [r for r in rows if r["load"] == "csm3" and r["cost"] <= budget(device)
          and not r["failure"] and np.isfinite(r["relative_error"])]
    return [min(ok, key=lambda r: r["relative_error"])] if ok else []
