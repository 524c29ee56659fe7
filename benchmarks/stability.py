"""Stability study (docs/stability.md): the largest stable time step of each integrator against
mesh size, implicit methods beyond it, and the StVK failure of seed §6.1.

``limits``: the clamped beam on 7×2 … 56×16 cells, ν = 0.3 and 0.45: the largest dt at which
--steps steps from small random velocities pass the failure checks, bisected against the
prediction 2/ω_max (2√2/ω_max for RK4). ``implicit``: implicit Euler and midpoint at 1–100 × the
symplectic-Euler limit on 14×4 against a converged explicit reference. ``stvk``: P₁₁(a) at
F = diag(a, 1) (seed Fig. 20) and the mean nodal elastic force in ``crush`` (Fig. 22).
Writes docs/stability.csv, stability_implicit.csv, stability.png, stress_response.png and
crush_force.png (``--only`` picks the parts).
"""

import time
from operator import attrgetter

import numpy as np

import harness
import warp as wp

from warp_fvm import Simulation, load_scene, parse_scene, quiet
from warp_fvm.core.materials import lame, material_class
from warp_fvm.core.stability import critical_dt
from warp_fvm.io.scene_build import scene_omega_max

CELLS = ([7, 2], [14, 4], [28, 8], [56, 16])
EXPLICIT = ("symplectic_euler", "verlet", "rk4")
LIMITS = harness.Table(("method", 17, ""), ("nu", 5, ""), ("cells", 8, ""), ("h [m]", 7, ".4f"),
                       ("predicted", 10, ".4e"), ("measured", 10, ".4e"), ("ratio", 6, ".3f"))
IMPLICIT = harness.Table(("method", 17, ""), ("dt/limit", 8, ""), ("bounded", 8, ""),
                         ("rms err [m]", 12, ".4e"), ("Newton/step", 11, ".2f"),
                         ("wall [s]", 8, ".2f"))
STRETCH = 1 / np.sqrt(3)  # the stretch a of StVK's largest compressive P₁₁ [-]


def scene(cells, poisson, method="symplectic_euler", dt=1e-3, steps=1000, every=100, **extra):
    """The beam of ``limits`` on ``cells`` [nx, ny]: ``steps`` steps of ``dt`` [s]."""
    return parse_scene(dict({
        "name": "stability", "precision": "float64",
        "mesh": {"length": 3.0, "height": 1.5, "origin": [0.0, -0.75], "cells": cells},
        "material": {"young": 1e5, "poisson": poisson, "density": 100.0},
        "time": {"dt": dt, "duration": dt * steps, "output_every": every},
        "integrator": {"method": method}, "fixed": [{"side": "left"}]}, **extra))


def largest_stable_dt(cells, poisson, method, predicted, steps, seed=0) -> float:
    """The largest dt [s] (to 1 %, bisected in [0.2, 3] × ``predicted``) at which ``steps`` steps
    from random vertex velocities (1e-3 m/s) pass the failure checks; NaN if 0.2 × fails."""
    def stable(dt):
        sim = Simulation(scene(cells, poisson, method, dt, steps), "cpu")
        v = 1e-3 * np.random.default_rng(seed).standard_normal((sim.model.vertex_count, 2))
        v[sim.model.fixed_mask] = 0.0
        sim.state.v.assign(v.astype(sim.model.precision.state_np))
        return harness.run_checked(sim, sim.scene.time.output_every)[1] is None

    lo, hi = 0.2 * predicted, 3.0 * predicted  # log-midpoint 0.77 p: not the prediction itself
    if not stable(lo):
        return float("nan")
    while hi / lo > 1.01:
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def implicit_rows(poisson=0.3, cells=(14, 4), duration=2.0):
    """Implicit methods far past the explicit limit dt_c: boundedness, the rms probe error [m]
    against Verlet at 0.1 dt_c (the probe every 10 steps), Newton iterations per step."""
    cells = list(cells)
    dt_c = critical_dt(scene_omega_max(scene(cells, poisson)))
    load = {"traction": [{"side": "right", "value": [0.0, -500.0]}]}
    steps = round(duration / (0.1 * dt_c)) // 10 * 10  # the reference probe every 10 steps
    ref = Simulation(scene(cells, poisson, "verlet", 0.1 * dt_c, steps, 10, **load), "cpu")
    probe = attrgetter("time", "probe_uy")  # (t [s], probe u_y [m]) of a frame
    t_ref, u_ref = np.array([(0.0, 0.0)] + harness.run_checked(ref, 10, probe)[0]).T
    rows = []
    for method in ("implicit_euler", "implicit_midpoint"):
        for factor in (1, 10, 50, 100):
            dt = factor * dt_c
            sc = scene(cells, poisson, method, dt, max(1, round(duration / dt)), 1, **load)
            sim, start = Simulation(sc, "cpu"), time.perf_counter()
            tu, failure = harness.run_checked(sim, 1, probe)
            t, u = np.array([(0.0, 0.0)] + tu[:-1 if failure else None]).T  # the failed one out
            err, stats = np.sqrt(np.mean((u - np.interp(t, t_ref, u_ref)) ** 2)), sim.solver.stats
            rows.append(dict(method=method, dt_over_explicit_limit=factor, dt=dt,
                             bounded=failure is None, rms_probe_error=err,
                             peak_reference=np.abs(u_ref).max(),
                             newton_per_step=stats.newton / max(stats.steps, 1),
                             wall_s=time.perf_counter() - start,
                             failure="" if failure is None else str(failure)[:80]))
    return rows


def plot(rows, out):
    """out/stability.png: measured and predicted limits against h, one panel per ν."""
    fig, axes = harness.figure(1, 2, figsize=(10, 4), sharey=True)
    for ax, nu in zip(axes, (0.3, 0.45)):
        for m, color in zip(EXPLICIT, ("C0", "C1", "C2")):
            sel = [r for r in rows if r["method"] == m and r["poisson"] == nu]
            h = [r["h"] for r in sel]
            ax.loglog(h, [r["measured_dt"] for r in sel], "o", color=color, label=f"{m} measured")
            ax.loglog(h, [r["predicted_dt"] for r in sel], "-", color=color, alpha=0.6,
                      label=f"{m} predicted")
        ax.set(title=f"Poisson's ratio {nu}", xlabel="cell width h [m]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("largest stable dt [s]")
    axes[0].legend(fontsize=7)
    harness.save(fig, out / "stability.png")


def p11(model: str, a: np.ndarray, lam: float, mu: float) -> np.ndarray:
    """P₁₁ [Pa] at F = diag(a, 1) for each stretch a, from the law's ``pk1``; lam, mu [Pa]."""
    F = np.zeros((len(a), 2, 2))
    F[:, 0, 0], F[:, 1, 1] = a, 1.0
    F = wp.array(F, dtype=wp.types.matrix((2, 2), wp.float64), device="cpu")
    pk1 = material_class(model).funcs(wp.float64).pk1
    return wp.map(pk1, F, wp.float64(lam), wp.float64(mu), device="cpu").numpy()[:, 0, 0]


def stvk_figures(out) -> None:
    """out/stress_response.png, and out/crush_force.png: the mean magnitude of the elastic force
    on the free vertices [N] at each output frame of ``crush``, until it fails or ends."""
    lam, mu = lame(1e5, 0.3)
    s = np.linspace(-1.5, 1.5, 301)
    fig, ax = harness.figure(figsize=(6, 4))
    for model, style in (("stvk", "-"), ("neo_hookean", "--")):
        ax.plot(s, p11(model, s, lam, mu) / 1e3, style, label=model)
    ax.axhline(0, color="k", lw=0.5)
    ax.axvline(STRETCH, color="gray", ls=":", lw=1)
    ax.text(STRETCH, ax.get_ylim()[0] * 0.9, " a = 1/√3", color="gray")
    ax.set(xlabel="stretch a  (F = diag(a, 1))", ylabel="P₁₁ [kPa]",
           title="1D stress response, E = 1e5 Pa, ν = 0.3")
    ax.legend()
    harness.save(fig, out / "stress_response.png")
    worst = -p11("stvk", np.array([STRETCH]), lam, mu)[0]
    print(f"StVK largest compressive resistance: {worst:.4g} Pa at a = 1/sqrt(3)")
    fig, ax = harness.figure(figsize=(6, 4))
    for model in ("stvk", "neo_hookean"):
        sim = Simulation(load_scene("crush", [f'material.model="{model}"']), "cpu")
        free = ~sim.model.fixed_mask
        tf, failed = harness.run_checked(sim, sim.scene.time.output_every, lambda frame: (
            frame.time, np.linalg.norm(sim.elastic_forces()[free], axis=1).mean()))
        t, f = np.array([(0.0, 0.0)] + tf).T
        end = f"failed at t = {failed.time:.3g} s" if failed else "completed"
        ax.plot(t, f, label=f"{model} ({end})")
        print(f"crush, {model}: {end}; peak mean |f| {f.max():.4g} N at "
              f"t = {t[np.argmax(f)]:.3g} s")
    ax.set(xlabel="t [s]", ylabel="mean |elastic force| per vertex [N]",
           title="crush: compressive end traction 15 kPa")
    ax.legend()
    harness.save(fig, out / "crush_force.png")


def main():
    p = harness.parser(__doc__, device=False, out="docs",
                       quick="the two coarsest meshes, ν = 0.3, 0.2 s of implicit runs")
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--only", default="limits,implicit,stvk", help="comma-separated parts")
    a = p.parse_args()
    quiet()
    parts = a.only.split(",")
    if "limits" in parts:
        rows = []
        print(LIMITS.header())
        for nu in (0.3,) if a.quick else (0.3, 0.45):
            for cells in CELLS[:2] if a.quick else CELLS:
                omega = scene_omega_max(scene(cells, nu))
                for m in EXPLICIT:
                    pred = critical_dt(omega, m)
                    meas = largest_stable_dt(cells, nu, m, pred, a.steps)
                    rows.append(dict(method=m, poisson=nu, cells=f"{cells[0]}x{cells[1]}",
                                     h=3.0 / cells[0], omega_max=omega, predicted_dt=pred,
                                     measured_dt=meas, ratio=meas / pred))
                    print(LIMITS.row(m, nu, rows[-1]["cells"], 3.0 / cells[0], pred, meas,
                                     meas / pred), flush=True)
        harness.write_csv(a.out / "stability.csv", rows)
        plot(rows, a.out)
    if "implicit" in parts:
        imp = implicit_rows(duration=0.2 if a.quick else 2.0)
        print("\n" + IMPLICIT.header())
        for r in imp:
            print(IMPLICIT.row(r["method"], r["dt_over_explicit_limit"], str(r["bounded"]),
                               r["rms_probe_error"], r["newton_per_step"], r["wall_s"])
                  + f"  {r['failure']}")
        print(f"(reference peak |probe uy| = {imp[0]['peak_reference']:.4f} m)")
        harness.write_csv(a.out / "stability_implicit.csv", imp)
    if "stvk" in parts:
        stvk_figures(a.out)
    print(f"wrote {a.out}: {a.only}")


if __name__ == "__main__":
    main()
