"""Material law, elastic forces and the explicit dynamics: physical invariants on the CPU."""

import numpy as np
import pytest
import warp as wp

from conftest import beam
from warp_fvm import Simulation, parse_scene
from warp_fvm.core.materials import lame, material_class


def _material_kernel(model="stvk"):
    law = material_class(model).funcs(wp.float64)
    mat22d = wp.types.matrix((2, 2), wp.float64)

    @wp.kernel(module="unique")
    def evaluate(F: wp.array(dtype=mat22d), dF: wp.array(dtype=mat22d), lam: wp.float64,
                 mu: wp.float64, P: wp.array(dtype=mat22d), psi: wp.array(dtype=wp.float64),
                 dP: wp.array(dtype=mat22d)):
        i = wp.tid()
        P[i] = law.pk1(F[i], lam, mu)
        psi[i] = law.energy(F[i], lam, mu)
        dP[i] = law.dpk1(F[i], dF[i], lam, mu)

    def run(F, lam, mu, dF=None):
        dF = np.zeros_like(F) if dF is None else dF
        arrays = [wp.array(a, dtype=mat22d, device="cpu") for a in (F, dF)]
        P = wp.zeros(len(F), dtype=mat22d, device="cpu")
        psi = wp.zeros(len(F), dtype=wp.float64, device="cpu")
        dP = wp.zeros(len(F), dtype=mat22d, device="cpu")
        wp.launch(evaluate, len(F), inputs=[*arrays, lam, mu, P, psi, dP], device="cpu")
        return P.numpy(), psi.numpy(), dP.numpy()

    return run


def test_lame_parameters():
    lam, mu = lame(1.0e5, 0.3)
    assert lam == pytest.approx(1.0e5 * 0.3 / (1.3 * 0.4)) and mu == pytest.approx(1.0e5 / 2.6)
    lam_s, mu_s = lame(1.0e5, 0.3, "stress")
    assert mu_s == mu and lam_s == pytest.approx(2 * lam * mu / (lam + 2 * mu))
    assert lam_s == pytest.approx(1.0e5 * 0.3 / (1 - 0.09))  # E ν / (1 − ν²)


MODELS = ["stvk", "linear", "neo_hookean"]


@pytest.mark.parametrize("model", MODELS)
def test_pk1_is_energy_gradient_and_dpk1_its_derivative(cpu, model):
    """P = ∂Ψ/∂F and dP = (∂P/∂F) : dF, by central differences on random F."""
    rng = np.random.default_rng(7)
    F = np.eye(2) + rng.uniform(-0.6, 0.6, (20, 2, 2))
    dF = rng.standard_normal((20, 2, 2))
    lam, mu = lame(1.0e5, 0.3)
    run = _material_kernel(model)
    P, psi, dP = run(F, lam, mu, dF)
    h = 1e-6
    for a in range(2):
        for b in range(2):
            step = np.zeros((2, 2))
            step[a, b] = h
            up, dn = run(F + step, lam, mu)[1], run(F - step, lam, mu)[1]
            np.testing.assert_allclose(P[:, a, b], (up - dn) / (2 * h), rtol=1e-6, atol=1e-3)
    Pu, Pd = run(F + h * dF, lam, mu)[0], run(F - h * dF, lam, mu)[0]
    np.testing.assert_allclose(dP, (Pu - Pd) / (2 * h), rtol=1e-6, atol=1e-3)
    # Stress- and energy-free at rest.
    P0, psi0, _ = run(np.eye(2)[None], lam, mu)
    assert np.abs(P0).max() < 1e-9 and abs(psi0[0]) < 1e-9


def test_stvk_energy_of_uniaxial_stretch(cpu):
    lam, mu = lame(1.0e5, 0.3)
    e = 0.5 * (1.2**2 - 1)  # Ψ = ½λ e² + μ e², e = ½(a² − 1)
    _, psi, _ = _material_kernel()(np.array([[[1.2, 0.0], [0.0, 1.0]]]), lam, mu)
    assert psi[0] == pytest.approx(0.5 * lam * e * e + mu * e * e, rel=1e-12)


def test_models_share_the_small_strain_law(cpu):
    """All three linearise to Hooke's law: dP(I; dF) agree, and P ≈ σ at 1e-6 strain."""
    rng = np.random.default_rng(3)
    dF = rng.standard_normal((10, 2, 2))
    lam, mu = lame(1.0e5, 0.3)
    I = np.tile(np.eye(2), (10, 1, 1))
    tangents = [_material_kernel(m)(I, lam, mu, dF)[2] for m in MODELS]
    for t in tangents[1:]:
        np.testing.assert_allclose(t, tangents[0], rtol=1e-12, atol=1e-9)
    small = [_material_kernel(m)(I + 1e-6 * dF, lam, mu)[0] for m in MODELS]
    for P in small[1:]:
        np.testing.assert_allclose(P, small[0], rtol=1e-5, atol=1e-6 * lam)


def test_neo_hookean_restores_inverted_triangles(cpu):
    """StVK stops resisting below a = 1/√3 and pulls toward collapse for a < 0; Neo-Hookean's
    P₁₁ stays negative (pushing back) for every compression, through a ≤ 0."""
    lam, mu = lame(1.0e5, 0.3)
    a = np.linspace(-0.8, 0.95, 50)
    F = np.zeros((50, 2, 2))
    F[:, 0, 0], F[:, 1, 1] = a, 1.0
    P_nh = _material_kernel("neo_hookean")(F, lam, mu)[0][:, 0, 0]
    P_sv = _material_kernel("stvk")(F, lam, mu)[0][:, 0, 0]
    assert (P_nh < 0).all()
    assert (P_sv[a < 0] > 0).all()  # StVK: an inverted triangle is pushed further inside out
    assert np.isfinite(P_nh).all()


def elastic_forces(sim, x):
    """Nodal elastic forces [N] of positions x, from the simulation's own kernel."""
    return sim.model.elastic_forces(x)


def test_rigid_motions_give_zero_force(cpu):
    sim = Simulation(parse_scene(beam(mesh__cells=[8, 3])), cpu)
    X = sim.model.rest
    th = 0.7
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    scale = 1.0e5 * 0.5  # E × typical edge: the force of a unit strain
    for x in (X + [3.0, -2.0], X @ R.T, X @ R.T + [1.0, 1.0]):
        assert np.abs(elastic_forces(sim, x)).max() < 1e-9 * scale
    # A genuine stretch does produce forces, which sum to zero (momentum conservation).
    f = elastic_forces(sim, X * [1.1, 1.0])
    assert np.abs(f).max() > 1e-2 * scale
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-9 * scale)


def test_fixed_vertices_never_move(cpu):
    scene = parse_scene(beam(traction=[{"side": "right", "value": [0.0, -2000.0]}],
                             gravity={"acceleration": [0.0, -9.81]}))
    sim = Simulation(scene, cpu)
    fixed = sim.model.fixed_mask
    sim.step(200)
    x = sim.positions()
    assert np.array_equal(x[fixed], sim.model.rest[fixed])
    assert np.abs(x[~fixed] - sim.model.rest[~fixed]).max() > 1e-3  # the rest did move


def test_free_fall_is_discrete_symplectic_euler(cpu):
    """No fixed side: a body in gravity falls rigidly, v_n = n Δt g, x_n = X + Δt² g n(n+1)/2."""
    g = np.array([0.3, -9.81])
    scene = parse_scene(beam(fixed=None, gravity={"acceleration": g.tolist()}))
    sim = Simulation(scene, cpu)
    dt, n = scene.time.dt, 150
    sim.step(n)
    np.testing.assert_allclose(sim.velocities(), np.tile(n * dt * g, (sim.model.vertex_count, 1)),
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.positions(), sim.model.rest + dt * dt * g * n * (n + 1) / 2,
                               rtol=0, atol=1e-12)


def test_traction_total_and_work(cpu):
    """Σ nodal traction = t × side length; W = F·Δx for a free body pulled by a constant load."""
    scene = parse_scene(beam(fixed=None, traction=[{"side": "right", "value": [400.0, 0.0]}]))
    sim = Simulation(scene, cpu)
    _, _, force, _ = sim.model.traction_entries
    np.testing.assert_allclose(force.sum(axis=0), [400.0 * 1.5, 0.0], rtol=1e-14)
    sim.step(40)
    frame = sim.diagnostics()
    assert frame.external_work > 0
    # Kinetic + elastic equals the work done, up to the O(Δt) error of the scheme.
    assert frame.kinetic + frame.elastic == pytest.approx(frame.external_work, rel=0.05)


def test_traction_window(cpu):
    scene = parse_scene(beam(fixed=None, traction=[{"side": "right", "value": [400.0, 0.0],
                                                    "start": 0.01, "stop": 0.02}]))
    sim = Simulation(scene, cpu)
    sim.step(10)  # steps at t = 0 … 0.009: inactive
    assert np.abs(sim.velocities()).max() < 1e-12  # only round-off of the rest state
    sim.step(20)
    w = sim.diagnostics().external_work
    sim.step(20)  # after stop: no more work
    assert w > 0 and sim.diagnostics().external_work == w


def _probe_history(name, cpu, steps=300, every=10):
    from warp_fvm import load_scene
    from conftest import SCENES

    sim = Simulation(load_scene(SCENES / f"{name}.toml", ['precision="float64"']), cpu)
    out = []
    for _ in range(steps // every):
        sim.step(every)
        f = sim.diagnostics()
        out.append((f.probe_ux, f.probe_uy))
    return np.array(out), sim


def test_up_and_down_traction_are_mirror_images(cpu):
    down, _ = _probe_history("cantilever_traction", cpu)
    up, _ = _probe_history("cantilever_traction_up", cpu)
    assert np.abs(down[:, 1]).max() > 0.1  # it bends
    np.testing.assert_allclose(up[:, 1], -down[:, 1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(up[:, 0], down[:, 0], rtol=0, atol=1e-9)


def test_stiffer_beam_bends_less(cpu):
    base, _ = _probe_history("cantilever_traction", cpu, steps=400)
    stiff, _ = _probe_history("cantilever_traction_stiff", cpu, steps=400)
    assert stiff[:, 1].min() > base[:, 1].min()


def test_free_compressed_energy_band(cpu):
    """Total energy stays in a narrow band with no drift over 2000 steps."""
    from warp_fvm import load_scene
    from conftest import SCENES

    scene = load_scene(SCENES / "free_compressed.toml")
    sim = Simulation(scene, cpu)
    totals, start = [], sim.diagnostics()
    for _ in range(200):
        sim.step(10)
        totals.append(sim.diagnostics().total)
    totals = np.array(totals)
    e0 = start.elastic
    assert e0 > 1000  # the 10% compression stores energy
    assert np.ptp(totals) < 0.10 * e0
    q = len(totals) // 4
    assert abs(totals[-q:].mean() - totals[:q].mean()) < 0.01 * e0


def test_graph_replay_matches_direct_launches(cpu):
    scene = parse_scene(beam(traction=[{"side": "right", "value": [0.0, -500.0], "stop": 0.03}],
                             gravity={"acceleration": [0.0, -9.81]}))
    a, b = Simulation(scene, cpu, use_graph=False), Simulation(scene, cpu, use_graph=True)
    for _ in range(5):
        a.step(10)
        b.step(10)
    b.step(3)
    a.step(3)
    assert np.array_equal(a.positions(), b.positions())
    assert a.diagnostics() == b.diagnostics()


def test_damping_dissipates_and_until_static_stops(cpu):
    """Mass damping drains energy; until_static stops at rest with the static answer."""
    from warp_fvm import run_scene

    base = beam(traction=[{"side": "right", "value": [0.0, -500.0]}], mesh__cells=[12, 3])
    undamped = Simulation(parse_scene(base), cpu)
    damped = Simulation(parse_scene(dict(base, damping={"mass": 20.0})), cpu)
    for sim in (undamped, damped):
        sim.step(400)
    u, d = undamped.diagnostics(), damped.diagnostics()
    assert abs(u.total) < 0.01 * u.external_work  # undamped: the work done is all still there
    assert d.total < -0.5 * d.external_work  # damped: most of it has been dissipated
    static = dict(base, damping={"mass": 20.0},
                  time={"dt": 1e-3, "duration": 50.0, "output_every": 100, "until_static": True})
    result = run_scene(parse_scene(static), cpu)
    assert result.at_rest and result.steps < 50_000
    sim = Simulation(parse_scene(static), cpu)
    sim.step(result.steps)
    assert sim.residual() < 1e-5
    # The static deflection does not depend on the damping used to reach it.
    other = run_scene(parse_scene(dict(static, damping={"mass": 40.0})), cpu)
    assert other.frames[-1].probe_uy == pytest.approx(result.frames[-1].probe_uy, rel=1e-4)


@pytest.mark.parametrize("model", ["stvk", "neo_hookean"])
def test_gather_assembly_matches_atomic_scatter(cpu, model):
    """The fused gather step equals the scatter step to round-off, with graphs of odd length."""
    data = beam(traction=[{"side": "right", "value": [0.0, -800.0], "stop": 0.02}],
                gravity={"acceleration": [0.0, -9.81]}, mesh__diagonal="alternate")
    data["material"]["model"] = model
    scene = parse_scene(data)
    a = Simulation(scene, cpu)
    b = Simulation(scene, cpu, assembly="gather")
    c = Simulation(scene, cpu, assembly="gather", use_graph=False)
    for n in (7, 7, 10, 3, 7):
        for sim in (a, b, c):
            sim.step(n)
    assert np.array_equal(b.positions(), c.positions())  # graph replay = direct launches
    np.testing.assert_allclose(b.positions(), a.positions(), rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.velocities(), a.velocities(), rtol=0, atol=1e-9)
    fa, fb = a.diagnostics(), b.diagnostics()
    assert fb.external_work == pytest.approx(fa.external_work, rel=1e-10)
    assert fb.total == pytest.approx(fa.total, rel=1e-9, abs=1e-9)


def test_gather_only_for_symplectic_euler(cpu):
    with pytest.raises(ValueError, match="gather assembly"):
        Simulation(parse_scene(beam(integrator={"method": "verlet"})), cpu, assembly="gather")
