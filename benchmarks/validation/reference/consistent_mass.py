"""CSM3 with the lumped dual mass against the consistent P1 mass: the same forces, the same step,
the same estimator, the P2 reference.

    python benchmarks/validation/reference/consistent_mass.py [--quick] [--blend A,B,...]

warp_fvm's explicit step is symplectic Euler with the lumped (median-dual) mass M_L = diag(ρ A_i):

    v_{n+1} = v_n + Δt M⁻¹ (f(x_n) + f_ext),    x_{n+1} = x_n + Δt v_{n+1}    (free vertices).

The P1 displacement field's *consistent* mass is M_C = Σ_e ρ A_e (1 + δ_ij)/12 over the
triangles e (i, j their corners; each row of a triangle sums to ρ A_e/3, so Σ_j M_C,ij = ρ A_i:
the row sums are the lumped masses, and the gravity load M_L g = ∫ρ g N_i is the same for both).
This script runs the step above with M = M_L, with M = M_C (a sparse LU of M_C over the free
vertices, made once with SciPy, solved every step), and with the blend
M_α = (1 − α) M_L + α M_C (``--blend``; α = 1 is M_C). The elastic force f(x) is the package's
own: ``Model.launch_forces`` (the edge-smoothed or triangle kernel of the scene), launched on the
Warp CPU device into arrays whose memory numpy shares (float64). Gravity: ``Model.external_load``.

Δt: 0.9 × the critical step 2/ω_max of M⁻¹K at rest, ω_max by power iteration of M⁻¹K with
the package's rest stiffness (``stability.rest_operator``), rounded down to a whole number of
steps per 1 ms sample as in ``csm3_problem.run``. The tip is sampled every 1 ms and measured by
``csm3_problem.estimate`` (``peaks.py``: the first whole period after release) against the P2
reference (``study.reference()``: 140 × 8, Δt = 1 ms) → ``consistent_mass.csv`` in this folder.
Wall time: the host-driven stepping loop on the Warp CPU device (one launch and one sparse solve
a step; not the package's graph-replayed loop, so compare walls only within this table).
Needs SciPy (the optional extra ``reference``).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE.parents[1]))
import csm3_problem  # noqa: E402
import harness  # noqa: E402
import study  # noqa: E402

SAFETY = 0.9  # Δt / critical step
POWER_ITERATIONS = 400
CONFIGS = (("edge", 70, 4), ("edge", 140, 8), ("triangle", 70, 4), ("triangle", 140, 8))
QUICK = (("edge", 70, 4),)


def consistent_mass(model) -> "scipy.sparse.csr_matrix":
    """M_C [kg], scalar (one per vertex pair), sparse [vertex_count, vertex_count]."""
    import scipy.sparse as sp

    tri, area = model.triangles, model.geometry.triangle_area
    rho = np.array([m.density for m in model.materials])[model.triangle_variant]
    rows = np.repeat(tri, 3, axis=1).ravel()
    cols = np.tile(tri, (1, 3)).ravel()
    local = (np.ones((3, 3)) + np.eye(3)) / 12.0
    vals = (rho * area)[:, None, None] * local[None]
    n = model.vertex_count
    return sp.csr_matrix((vals.ravel(), (rows, cols)), shape=(n, n))


class MassSolve:
    """a = M_α⁻¹ r on the free vertices (M_α = (1 − α) M_L + α M_C); zero on the fixed ones."""

    def __init__(self, model, alpha: float):
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        self.free = np.flatnonzero(~model.fixed_mask)
        self.alpha = alpha
        if alpha == 0.0:
            self.inv = 1.0 / model.mass[self.free, None]
            self.lu = None
        else:
            m = (1.0 - alpha) * sp.diags(model.mass) + alpha * consistent_mass(model)
            self.matrix = m.tocsr()[self.free][:, self.free].tocsc()
            self.lu = splu(self.matrix)

    def __call__(self, r: np.ndarray) -> np.ndarray:
        """M_α⁻¹ r over the free vertices, shape [free_count, 2]."""
        return r * self.inv if self.lu is None else self.lu.solve(r)

    def apply(self, u: np.ndarray) -> np.ndarray:
        """M_α u over the free vertices."""
        return u / self.inv if self.lu is None else self.matrix @ u


def omega_max(model, solve: MassSolve) -> float:
    """ω_max [rad/s] of M_α⁻¹K at rest (power iteration, the package's rest stiffness)."""
    from warp_fvm.core.stability import rest_operator

    g = model.geometry
    apply = rest_operator(g, model.triangles, model.lam, model.mu, model.edge_geometry)
    free = solve.free
    rng = np.random.default_rng(0)
    u = np.zeros((model.vertex_count, 2))
    y = rng.standard_normal((len(free), 2))
    value = 0.0
    for _ in range(POWER_ITERATIONS):
        u[free] = y
        ky = apply(u)[free]
        new = float(np.sum(y * ky) / np.sum(y * solve.apply(y)))  # Rayleigh quotient
        y = solve(ky)
        y /= np.linalg.norm(y)
        if abs(new - value) <= 1e-7 * new:
            value = new
            break
        value = new
    return float(np.sqrt(value))


def run(scheme: str, nx: int, ny: int, alpha: float) -> dict:
    """One CSM3 run with mass M_α: the estimates against the reference, Δt, wall [s]."""
    import warp as wp

    from warp_fvm import Simulation, parse_scene

    c = csm3_problem.Config(nx, ny, scheme, precision="float64")
    sim = Simulation(parse_scene(csm3_problem.scene_dict(c)), "cpu")
    model, tip = sim.model, sim.probes[0].vertices[0]
    solve = MassSolve(model, alpha)
    omega = omega_max(model, solve)
    limit = 2.0 / omega
    every = max(1, int(np.ceil(csm3_problem.SAMPLE / (SAFETY * limit) - 1e-9)))
    dt = csm3_problem.SAMPLE / every
    total = 1.6 * csm3_problem.PERIOD_GUESS * 1.05
    samples = int(np.ceil(total / csm3_problem.SAMPLE))
    free = solve.free
    x_dev = wp.array(model.initial_positions, dtype=model.k.vec2, device="cpu")
    f_dev = wp.zeros(model.vertex_count, dtype=model.k.vec2a, device="cpu")
    x, f = x_dev.numpy(), f_dev.numpy()  # views of the CPU arrays' memory, [n, 2] float64
    assert x.dtype == f.dtype == np.float64 and x.shape == f.shape == (model.vertex_count, 2)
    v = np.zeros((len(free), 2))
    load = model.external_load(0.0)[free]
    rest_tip = model.rest[tip].copy()
    t, u = np.zeros(samples + 1), np.zeros((samples + 1, 2))
    start = time.perf_counter()
    for n in range(1, samples + 1):
        for _ in range(every):
            f_dev.zero_()
            model.launch_forces(x_dev, f_dev)
            v += dt * solve(f[free] + load)
            x[free] += dt * v
        t[n], u[n] = n * csm3_problem.SAMPLE, x[tip] - rest_tip
    wall = time.perf_counter() - start
    est = csm3_problem.estimate(t, u[:, 0], u[:, 1])
    return {"scheme": scheme, "cells": c.cells, "mass": mass_name(alpha), "alpha": alpha,
            "omega_max": omega, "dt": dt, "steps": samples * every, "wall_s": wall,
            "frequency": est["frequency"], "uy_mean": est["uy_mean"],
            "uy_amplitude": est["uy_amplitude"]}


def mass_name(alpha: float) -> str:
    return {0.0: "lumped", 1.0: "consistent"}.get(alpha, f"blend {alpha:g}")


def main(argv=None) -> None:
    import warp as wp

    p = harness.parser(__doc__, device=False, quick="edge 70 × 4 only")
    p.add_argument("--blend", default="0,1", help="mass blends α to run (0 lumped, 1 consistent)")
    a = p.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    ref = study.reference()
    alphas = [float(s) for s in a.blend.split(",")]
    rows = []
    for scheme, nx, ny in QUICK if a.quick else CONFIGS:
        for alpha in alphas:
            r = study.versus_ref(run(scheme, nx, ny, alpha), ref)
            rows.append(r)
            print(f"{scheme:8s} {r['cells']:6s} {r['mass']:10s} dt {r['dt']:.3e} s: u_y "
                  f"{1e3 * r['uy_mean']:.3f} ± {1e3 * r['uy_amplitude']:.3f} mm "
                  f"({100 * r['uy_amplitude_vs_ref']:+.2f} %), f {r['frequency']:.5f} Hz "
                  f"({100 * r['frequency_vs_ref']:+.2f} %), {r['wall_s']:.1f} s", flush=True)
    path = HERE / ("consistent_mass_quick.csv" if a.quick else "consistent_mass.csv")
    print(f"wrote {harness.write_csv(path, rows)}")


if __name__ == "__main__":
    main()
