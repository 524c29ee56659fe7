"""Material law, elastic forces and the explicit dynamics: physical invariants on the CPU."""

import numpy as np
import pytest
import warp as wp

from conftest import beam
from warp_fvm import Simulation, parse_scene
from warp_fvm.material import lame, material_funcs


def _material_kernel():
    law = material_funcs(wp.float64, "stvk")
    mat22d = wp.types.matrix((2, 2), wp.float64)

    @wp.kernel(module="unique")
    def evaluate(F: wp.array(dtype=mat22d), lam: wp.float64, mu: wp.float64,
                 P: wp.array(dtype=mat22d), psi: wp.array(dtype=wp.float64)):
        i = wp.tid()
        P[i] = law.pk1(F[i], lam, mu)
        psi[i] = law.energy(F[i], lam, mu)

    def run(F, lam, mu):
        Fw = wp.array(F, dtype=mat22d, device="cpu")
        P = wp.zeros(len(F), dtype=mat22d, device="cpu")
        psi = wp.zeros(len(F), dtype=wp.float64, device="cpu")
        wp.launch(evaluate, len(F), inputs=[Fw, lam, mu, P, psi], device="cpu")
        return P.numpy(), psi.numpy()

    return run


def test_lame_parameters():
    lam, mu = lame(1.0e5, 0.3)
    assert lam == pytest.approx(1.0e5 * 0.3 / (1.3 * 0.4)) and mu == pytest.approx(1.0e5 / 2.6)
    lam_s, mu_s = lame(1.0e5, 0.3, "stress")
    assert mu_s == mu and lam_s == pytest.approx(2 * lam * mu / (lam + 2 * mu))
    assert lam_s == pytest.approx(1.0e5 * 0.3 / (1 - 0.09))  # E ν / (1 − ν²)


def test_pk1_is_energy_gradient(cpu):
    """P = ∂Ψ/∂F, by central differences on random F (including compressions)."""
    rng = np.random.default_rng(7)
    F = np.eye(2) + rng.uniform(-0.6, 0.6, (20, 2, 2))
    lam, mu = lame(1.0e5, 0.3)
    run = _material_kernel()
    P, psi = run(F, lam, mu)
    h = 1e-6
    for a in range(2):
        for b in range(2):
            dF = np.zeros((2, 2))
            dF[a, b] = h
            _, up = run(F + dF, lam, mu)
            _, dn = run(F - dF, lam, mu)
            np.testing.assert_allclose(P[:, a, b], (up - dn) / (2 * h), rtol=1e-6, atol=1e-3)
    # Energy of a known state: uniaxial stretch a, Ψ = ½λ e² + μ e², e = ½(a² − 1).
    e = 0.5 * (1.2**2 - 1)
    _, psi = run(np.array([[[1.2, 0.0], [0.0, 1.0]]]), lam, mu)
    assert psi[0] == pytest.approx(0.5 * lam * e * e + mu * e * e, rel=1e-12)


def elastic_forces(sim, x):
    """Nodal elastic forces [N] of positions x, from the simulation's own kernel."""
    m = sim.model
    xw = wp.array(x, dtype=m.k.vec2, device=sim.device)
    f = wp.zeros(m.vertex_count, dtype=m.k.vec2, device=sim.device)
    wp.launch(m.k.elastic_forces, m.triangle_count, inputs=[m.elements, xw, f], device=sim.device)
    return f.numpy()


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
    _, _, force, _ = sim.model.traction_entries()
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
