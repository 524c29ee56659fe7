"""Validation (issue 6): the FVM forces are those of linear (P1) FEM, the patch test, beam theory,
observed orders of convergence in space and time, and the seed's energy claim. CPU, float64.

The beam, convergence and energy checks run small versions of the studies in
``benchmarks/validation/`` (which make the tables and figures of ``docs/validation.md``).
"""

import sys
from pathlib import Path

import numpy as np
import pytest
import warp as wp

from warp_fvm import Simulation, parse_scene, rectangle
from warp_fvm.core.materials import lame

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks" / "validation"))

MODELS = ["stvk", "linear", "neo_hookean"]
YOUNG, POISSON = 1.0e5, 0.3


# -- an independent P1 FEM in numpy -----------------------------------------------------------
def pk1(F, model, lam, mu):
    """First Piola–Kirchhoff stress of each F [n, 2, 2], written out from the textbook laws."""
    I = np.eye(2)
    if model == "linear":
        eps = 0.5 * (F + F.transpose(0, 2, 1)) - I
        return lam * np.trace(eps, axis1=1, axis2=2)[:, None, None] * I + 2 * mu * eps
    if model == "stvk":
        E = 0.5 * (F.transpose(0, 2, 1) @ F - I)
        S = lam * np.trace(E, axis1=1, axis2=2)[:, None, None] * I + 2 * mu * E
        return F @ S
    # Stable Neo-Hookean (Smith et al. 2018) in 2D: P = μF + λ'(J − α) J F⁻ᵀ.
    lp, J = lam + mu, np.linalg.det(F)
    cof = J[:, None, None] * np.linalg.inv(F).transpose(0, 2, 1)
    return mu * F + lp * (J - (1 + mu / lp))[:, None, None] * cof


def p1_fem_forces(X, T, x, model, lam, mu):
    """Internal nodal forces of linear triangles, f_i = −Σ_e A_e P(F_e) ∇N_i^e.

    ∇N_a of corner a of triangle (a, b, c) is rot(X_c − X_b) / (2A) with rot(d) = (d_y, −d_x)
    written out: (y_b − y_c, x_c − x_b) / (2A); F_e = Σ_a x_a ⊗ ∇N_a.
    """
    Xa, Xb, Xc = X[T[:, 0]], X[T[:, 1]], X[T[:, 2]]
    ab, ac = Xb - Xa, Xc - Xa
    two_a = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]
    grads = []
    for p, q in ((Xb, Xc), (Xc, Xa), (Xa, Xb)):  # the edge opposite each corner
        grads.append(np.column_stack([p[:, 1] - q[:, 1], q[:, 0] - p[:, 0]]) / two_a[:, None])
    F = sum(np.einsum("ei,ej->eij", x[T[:, a]], grads[a]) for a in range(3))
    P = pk1(F, model, lam, mu)
    f = np.zeros_like(x)
    for a in range(3):
        np.add.at(f, T[:, a], -0.5 * two_a[:, None] * np.einsum("eij,ej->ei", P, grads[a]))
    return f, F


def p1_energy(X, T, x, model, lam, mu):
    """U = Σ_e A_e Ψ(F_e) for the central-difference check of the FEM forces (stvk only)."""
    _, F = p1_fem_forces(X, T, x, model, lam, mu)
    E = 0.5 * (F.transpose(0, 2, 1) @ F - np.eye(2))
    tr = np.trace(E, axis1=1, axis2=2)
    psi = 0.5 * lam * tr**2 + mu * np.einsum("eij,eij->e", E, E)
    a, b = X[T[:, 1]] - X[T[:, 0]], X[T[:, 2]] - X[T[:, 0]]
    area = 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    return float(np.sum(area * psi))


def perturbed_mesh(rng, cells=(8, 4), length=2.0, height=1.0, amount=0.3, diagonal="right"):
    """A rectangle mesh with its interior vertices moved randomly by up to ``amount`` cells."""
    mesh = rectangle(length, height, cells=cells, diagonal=diagonal)
    X = mesh.vertices.copy()
    interior = ~np.isin(np.arange(len(X)), mesh.sides["boundary"])
    cell = np.array([length / cells[0], height / cells[1]])
    X[interior] += rng.uniform(-amount, amount, (interior.sum(), 2)) * cell
    return X, mesh.triangles


def triangles_scene(X, T, model):
    return parse_scene({"precision": "float64",
                        "mesh": {"shape": "triangles", "vertices": X.tolist(),
                                 "triangles": T.tolist()},
                        "material": {"model": model, "young": YOUNG, "poisson": POISSON,
                                     "density": 100.0},
                        "time": {"dt": 1e-4, "duration": 1e-3}})


def warp_forces(sim, x):
    """Nodal elastic forces [N] of positions x from the simulation's own kernel."""
    return sim.model.elastic_forces(x)


@pytest.mark.parametrize("model", MODELS)
def test_fvm_forces_equal_p1_fem(cpu, model):
    """Median-dual FVM nodal forces = P1 FEM internal forces, to 1e-10 relative, on 3 random
    meshes × 3 random deformations (stretch, shear, rotation and nodal noise) each."""
    rng = np.random.default_rng(11)
    lam, mu = lame(YOUNG, POISSON)
    for diagonal in ("right", "left", "alternate"):
        X, T = perturbed_mesh(rng, diagonal=diagonal)
        sim = Simulation(triangles_scene(X, T, model), cpu)
        for _ in range(3):
            th = rng.uniform(-np.pi, np.pi)
            R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
            A = R @ (np.eye(2) + rng.uniform(-0.2, 0.2, (2, 2)))
            x = X @ A.T + rng.uniform(-1, 1, 2) + rng.uniform(-0.03, 0.03, X.shape)
            f_fem, F = p1_fem_forces(X, T, x, model, lam, mu)
            assert (np.linalg.det(F) > 0.2).all()  # no triangle inverted
            f_fvm = warp_forces(sim, x)
            scale = np.abs(f_fem).max()
            assert scale > 1e2  # a genuine deformation
            assert np.abs(f_fvm - f_fem).max() <= 1e-10 * scale


def test_p1_fem_forces_are_the_energy_gradient():
    """The reference itself: f = −∂U/∂x by central differences (stvk, float64)."""
    rng = np.random.default_rng(5)
    lam, mu = lame(YOUNG, POISSON)
    X, T = perturbed_mesh(rng, cells=(4, 3))
    x = X @ (np.eye(2) + rng.uniform(-0.2, 0.2, (2, 2))).T + rng.uniform(-0.03, 0.03, X.shape)
    f, _ = p1_fem_forces(X, T, x, "stvk", lam, mu)
    h = 1e-6
    for i, c in zip(rng.integers(0, len(X), 8), rng.integers(0, 2, 8)):
        up, dn = x.copy(), x.copy()
        up[i, c] += h
        dn[i, c] -= h
        grad = (p1_energy(X, T, up, "stvk", lam, mu)
                - p1_energy(X, T, dn, "stvk", lam, mu)) / (2 * h)
        assert -grad == pytest.approx(f[i, c], rel=1e-6, abs=1e-6 * np.abs(f).max())


@pytest.mark.parametrize("model", MODELS)
def test_patch_test_affine_deformation(cpu, model):
    """x = A X + b on an irregular mesh: every triangle has F = A (det F and Ψ uniform), every
    interior vertex has zero net force, and each boundary vertex feels exactly minus the load of
    the uniform traction t = P N, f_i = −½ Σ P N l over its two boundary edges (so that this
    traction holds the affine state in equilibrium)."""
    rng = np.random.default_rng(23)
    X, T = perturbed_mesh(rng, cells=(9, 5), amount=0.35, diagonal="alternate")
    scene = triangles_scene(X, T, model)
    sim = Simulation(scene, cpu)
    A = np.array([[1.08, 0.05], [-0.03, 0.94]])
    x = X @ A.T + [0.4, -0.2]
    sim.state.x.assign(x)
    frame = sim.diagnostics()
    psi, det = sim.energy_densities(), sim.det_f()
    assert np.ptp(det) <= 1e-13 and det[0] == pytest.approx(np.linalg.det(A), rel=1e-13)
    assert psi.min() > 0 and np.ptp(psi) <= 1e-11 * psi.max()
    lam, mu = lame(YOUNG, POISSON)
    P = pk1(A[None], model, lam, mu)[0]
    f = warp_forces(sim, x)
    scale = np.abs(P).max() * np.sqrt(sim.model.geometry.triangle_area.mean())  # |P| × edge
    boundary = np.isin(np.arange(len(X)), scene.mesh.sides["boundary"])
    assert np.abs(f[~boundary]).max() <= 1e-12 * scale
    # Boundary: P times the outward normal × length of each boundary edge, half to each end.
    edges = scene.mesh.sides["boundary"]
    d = X[edges[:, 1]] - X[edges[:, 0]]
    traction = np.column_stack([d[:, 1], -d[:, 0]]) @ P.T
    expected = np.zeros_like(f)
    np.add.at(expected, edges[:, 0], -0.5 * traction)
    np.add.at(expected, edges[:, 1], -0.5 * traction)
    np.testing.assert_allclose(f[boundary], expected[boundary], rtol=0, atol=1e-12 * scale)
    assert frame.elastic == pytest.approx(psi[0] * sim.model.geometry.triangle_area.sum(),
                                          rel=1e-12)


# -- beam theory (benchmarks/validation/beam.py) ------------------------------------------------
def test_slender_cantilever_static_deflection_within_2_percent(cpu):
    """L/h = 20, plane strain, 240 × 12 cells (alternate), linear: the tip deflection at rest
    (dynamic relaxation) is within 2 % of Timoshenko's δ_T (it is 1.8 % low: linear triangles
    lock in bending; the full study reaches 0.75 % on 400 × 20)."""
    import beam

    uy, _ = beam.static_deflection((240, 12), "alternate", "linear", tolerance=1e-4)
    ratio = -uy / beam.theory()["delta_t"]
    assert 0.98 <= ratio < 1.0


def test_slender_cantilever_first_frequency_within_2_percent(cpu):
    """The same beam on 200 × 10 cells, undamped under a suddenly applied load: the fitted first
    frequency is within 2 % of the Timoshenko-corrected Euler–Bernoulli f_T (1.3 % high)."""
    import beam

    f, mean, _ = beam.natural_frequency((200, 10), "alternate", "linear", periods=1.5)
    th = beam.theory()
    assert 1.0 < f / th["f_t"] <= 1.02
    # It oscillates about the static deflection (97.6 % of δ_T on this mesh).
    assert 0.96 < -mean / th["delta_t"] < 0.99


def test_edge_scheme_beats_triangles_at_four_cells_through_the_height(cpu):
    """The same beam on 80 × 4 cells (right diagonals), undamped under the sudden end load, one
    period fitted: the edge-smoothed strain's mean deflection and frequency are within 2 % and
    1 % of beam theory (−1.8 %, +0.1 %); linear triangles lock (−19 %, +11 %) and are at
    least five times further off."""
    import beam

    th = beam.theory()
    err = {}
    for scheme in ("edge", "triangle"):
        f, mean, _ = beam.natural_frequency((80, 4), "right", "linear", periods=1.0,
                                            scheme=scheme)
        err[scheme] = (-mean / th["delta_t"] - 1, f / th["f_t"] - 1)
    assert abs(err["edge"][0]) < 0.02 and abs(err["edge"][1]) < 0.01
    assert err["triangle"][0] < -0.1 and err["triangle"][1] > 0.05
    assert abs(err["triangle"][0]) > 5 * abs(err["edge"][0])
    assert abs(err["triangle"][1]) > 5 * abs(err["edge"][1])


def test_beam_theory_formulas():
    """δ_A < δ_T < δ_B (0.27 % apart at L/h = 20), and the first-order Timoshenko frequency
    correction agrees with a fine 1D Timoshenko FE model to 1e-4."""
    import beam

    th = beam.theory()
    assert th["delta_eb"] < th["delta_t"] < th["delta_b"] < 1.003 * th["delta_eb"]
    assert beam.mode_ratio() == pytest.approx(4.6478, abs=1e-4)
    assert beam.timoshenko_fe_frequency(100) == pytest.approx(th["f_t"], rel=1e-4)
    assert th["f_t"] == pytest.approx(0.99786 * th["f_eb"], rel=1e-5)


# -- convergence (benchmarks/validation/convergence.py) ----------------------------------------
def test_observed_spatial_order_is_two(cpu):
    """Clamped plate under gravity, h halved twice (16, 32, 64 cells a side): order ≈ 2 ± 0.3."""
    import convergence

    rows = convergence.space_study("plate", (16, 32, 64))
    assert rows[-1]["order"] == pytest.approx(2.0, abs=0.3)


def test_observed_temporal_order_is_one(cpu):
    """Symplectic Euler on the seed's base case: dt halved 4 times, each order 1 ± 0.3."""
    import convergence

    rows = convergence.time_study((1e-3, 5e-4, 2.5e-4, 1.25e-4, 6.25e-5), 1e-3 / 256, 0.1)
    orders = [r["order"] for r in rows[1:]]
    assert len(orders) == 4
    for p in orders:
        assert p == pytest.approx(1.0, abs=0.3)


# -- the seed's energy claim (benchmarks/validation/energy.py) ---------------------------------
@pytest.mark.parametrize("name", ["free_compressed", "traction_release"])
def test_energy_fluctuation_falls_when_dt_is_halved(cpu, name):
    """The band of the total energy roughly halves with dt (symplectic Euler: O(dt))."""
    import energy

    wide, narrow = (energy.fluctuation(name, energy.history(name, dt, duration=0.6))
                    for dt in (1e-3, 5e-4))
    assert 0 < narrow < 0.6 * wide


def test_cooks_membrane_converges_to_the_published_value(cpu):
    """Cook's membrane (linear plane stress, benchmarks/validation/cook.py): the edge strain is
    within 1 % of 23.96 on 16 × 16 and converges at second order; linear triangles lock, 10 %
    stiff on the same mesh. (The triangle row is also an independent check: a numpy P1 FEM
    gives 21.5922 on 16 × 16 at (48, 52).)"""
    import cook

    rows = {(r["scheme"], r["n"]): r for r in cook.study(levels=(8, 16), schemes=cook.SCHEMES)}
    edge, tri = rows["edge", 16], rows["triangle", 16]
    assert abs(edge["error"]) < 0.01, edge
    assert -0.11 < tri["error"] < -0.09, tri
    assert 1.8 < edge["order"] < 2.8, edge
    assert abs(tri["uy"] - 21.5922) < 1e-3
    assert edge["restep"] < 1e-8 and tri["restep"] < 1e-8  # a static solution
