"""The edge-smoothed strain scheme (``[scheme] strain = "edge"``, core/edges.py)."""

import numpy as np
import pytest

import warp_fvm as wf
from conftest import SCENES, beam
from warp_fvm import OutputOptions, RunControl, Simulation, load_scene, parse_scene, run_scene

LAWS = [wf.StVK, wf.Linear, wf.NeoHookean, wf.LogNeoHookean]


def _model(law=wf.StVK, cells=(5, 3), diagonal="alternate", fixed=None, precision="float64",
           perturb=0.0, seed=3):
    mesh = wf.rectangle(2.0, 1.0, cells=cells, diagonal=diagonal)
    if perturb:
        rng = np.random.default_rng(seed)
        X = mesh.vertices.copy()
        inner = (X[:, 0] > 0) & (X[:, 0] < 2) & (X[:, 1] > 0) & (X[:, 1] < 1)
        X[inner] += rng.uniform(-perturb, perturb, (inner.sum(), 2))
        mesh = wf.build_mesh(X, mesh.triangles, {"left": mesh.side_vertices("left")})
    b = wf.ModelBuilder(mesh, law(young=1e5, poisson=0.35, density=50.0), precision=precision,
                        scheme="edge")
    if fixed:
        b.fix(fixed)
    return b.finalize("cpu")


def numpy_edge_forces(X, T, x, law_energy, lam, mu, h=1e-7):
    """An independent assembly: edges and diamonds found here, F_k = Σ_t (A_t/3) F_t / A_k,
    U = Σ_k A_k Ψ(F_k); forces −∂U/∂x by central differences of U (float64)."""
    edges = {}
    for t, tri in enumerate(T):
        for a, b in ((0, 1), (1, 2), (2, 0)):
            edges.setdefault(tuple(sorted((tri[a], tri[b]))), []).append(t)

    def F_of(t, pos):
        i, j, k = T[t]
        D = np.column_stack([pos[j] - pos[i], pos[k] - pos[i]])
        D0 = np.column_stack([X[j] - X[i], X[k] - X[i]])
        return D @ np.linalg.inv(D0)

    a, b = X[T[:, 1]] - X[T[:, 0]], X[T[:, 2]] - X[T[:, 0]]
    area = 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])

    def energy(pos):
        U = 0.0
        for tris in edges.values():
            Ak = sum(area[t] / 3 for t in tris)
            Fk = sum(area[t] / 3 * F_of(t, pos) for t in tris) / Ak
            U += Ak * law_energy(Fk, lam, mu)
        return U

    f = np.zeros_like(x)
    for i in range(len(x)):
        for d in range(2):
            up, dn = x.copy(), x.copy()
            up[i, d] += h
            dn[i, d] -= h
            f[i, d] = -(energy(up) - energy(dn)) / (2 * h)
    return f, energy(x)


def stvk_energy(F, lam, mu):
    E = 0.5 * (F.T @ F - np.eye(2))
    return 0.5 * lam * np.trace(E) ** 2 + mu * np.sum(E * E)


def test_forces_are_the_gradient_of_the_smoothed_energy(cpu):
    model = _model(cells=(3, 2), perturb=0.08)
    rng = np.random.default_rng(1)
    x = model.rest @ np.array([[1.05, 0.1], [-0.08, 0.93]]).T + rng.uniform(
        -0.03, 0.03, model.rest.shape)
    lam, mu = model.lam, model.mu
    ref, U = numpy_edge_forces(model.rest, model.triangles, x, stvk_energy, lam, mu)
    got = model.elastic_forces(x)
    scale = np.abs(ref).max()
    assert np.abs(got - ref).max() < 1e-6 * scale  # central differences: h² error
    sim = Simulation.from_model(model, wf.SymplecticEuler(model), dt=1e-5)
    sim.state.x.assign(x)
    assert sim.diagnostics().elastic == pytest.approx(U, rel=1e-12)


@pytest.mark.parametrize("law", LAWS)
def test_patch_test_affine_state_is_exact(cpu, law):
    """An affine deformation gives F_k = A on every edge: the interior forces vanish and the
    boundary forces are those of the uniform stress."""
    model = _model(law, cells=(6, 4), perturb=0.07)
    mesh = model.mesh
    A = np.array([[1.08, 0.05], [-0.03, 0.94]])
    x = mesh.vertices @ A.T + [0.4, -0.2]
    f = model.elastic_forces(x)
    b = wf.ModelBuilder(mesh, law(young=1e5, poisson=0.35, density=50.0), precision="float64")
    f_triangle = b.finalize("cpu").elastic_forces(x)  # uniform F: both schemes agree
    np.testing.assert_allclose(f, f_triangle, rtol=0, atol=1e-9 * np.abs(f).max())
    boundary = np.unique(mesh.sides["boundary"])
    inner = np.setdiff1d(np.arange(mesh.vertex_count), boundary)
    assert np.abs(f[inner]).max() < 1e-9 * np.abs(f).max()
    fields = wf.eval_fields(model, x)
    np.testing.assert_allclose(fields.F, np.broadcast_to(A, fields.F.shape), atol=1e-13)


def _stiffness(model):
    n = model.vertex_count
    K = np.zeros((2 * n, 2 * n))
    for c in range(2 * n):
        u = np.zeros((n, 2))
        u.flat[c] = 1e-6
        K[:, c] = -(model.elastic_forces(model.rest + u) - model.elastic_forces(model.rest)).ravel() / 1e-6
    return 0.5 * (K + K.T)


@pytest.mark.parametrize("diagonal", ["right", "alternate"])
def test_no_spurious_zero_energy_modes_on_a_free_mesh(cpu, diagonal):
    """Three rigid modes and no more: the smallest non-rigid eigenvalue stays a fair share of
    the triangle scheme's (vertex-cell smoothing would add zero modes)."""
    edge = _model(wf.Linear, cells=(4, 3), diagonal=diagonal)
    mesh = edge.mesh
    triangle = wf.ModelBuilder(mesh, wf.Linear(young=1e5, poisson=0.35, density=50.0),
                               precision="float64").finalize("cpu")
    ev_e = np.linalg.eigvalsh(_stiffness(edge))
    ev_t = np.linalg.eigvalsh(_stiffness(triangle))
    scale = ev_t[-1]
    assert (np.abs(ev_e[:3]) < 1e-6 * scale).all()  # rigid: two translations, one rotation
    assert ev_e[3] > 0.1 * ev_t[3]  # the first deformation mode: softer, but not zero
    assert ev_e[-1] <= ev_t[-1] * (1 + 1e-9)  # smoothing softens: a larger stable step


def test_momentum_is_conserved_and_energy_bounded(cpu):
    model = _model(cells=(6, 3))
    rng = np.random.default_rng(2)
    v0 = rng.uniform(-0.2, 0.2, model.rest.shape)
    sim = Simulation.from_model(model, wf.SymplecticEuler(model), dt=0.1 * model.critical_dt())
    sim.state.v.assign(v0)
    p0 = (model.mass[:, None] * v0).sum(axis=0)
    e0 = sim.diagnostics().total
    totals = []
    for _ in range(40):
        sim.step(25)
        totals.append(sim.diagnostics().total)
    p1 = (model.mass[:, None] * sim.velocities()).sum(axis=0)
    np.testing.assert_allclose(p1, p0, atol=1e-12 * np.abs(p0).max() + 1e-14)
    assert np.ptp(totals) < 0.05 * e0 and abs(totals[-1] - e0) < 0.05 * e0


def test_predicted_critical_step_holds_for_the_edge_scheme(cpu):
    """Stable at 0.95 × the predicted step, unstable (exit 3) at 1.1 ×."""
    base = ["scheme.strain=edge", 'precision="float64"']
    scene = load_scene(SCENES / "cantilever_traction.toml", base)
    sim = Simulation(scene, cpu)
    dt_c = sim.critical_dt()
    tri = Simulation(load_scene(SCENES / "cantilever_traction.toml"), cpu).critical_dt()
    assert dt_c > tri  # smoothing softens the stiffest mode
    for factor, fails in ((0.95, False), (1.1, True)):
        s = load_scene(SCENES / "cantilever_traction.toml",
                       base + [f"time.dt={factor * dt_c!r}", "time.duration=2.0"])
        r = run_scene(s, "cpu", None, outputs=OutputOptions(usd=False, plot=False))
        assert (r.failure is not None) == fails, (factor, r.failure)


@pytest.mark.parametrize("method", ["verlet", "rk4", "implicit_euler", "implicit_midpoint"])
def test_every_integrator_runs_the_edge_scheme(cpu, method):
    """Each integrator agrees with symplectic Euler at a small step; the implicit ones converge
    (the tangent goes through the smoothing)."""
    dt = 2e-4
    over = ["scheme.strain=edge", 'precision="float64"', f"time.dt={dt}", "time.duration=0.1"]
    ref = Simulation(load_scene(SCENES / "cantilever_traction.toml", over), cpu)
    sim = Simulation(load_scene(SCENES / "cantilever_traction.toml",
                                over + [f"integrator.method={method}"]), cpu)
    for s in (ref, sim):
        s.step(500)
        s.check(s.diagnostics())
    amplitude = np.abs(ref.positions() - ref.model.rest).max()
    assert np.abs(sim.positions() - ref.positions()).max() < 0.02 * amplitude
    if method.startswith("implicit"):
        assert sim.solver.stats.newton / sim.solver.stats.steps < 6


def test_edge_scheme_sweep_checkpoint_and_precisions(cpu, tmp_path):
    """Sweeps of the edge scheme equal single runs; resume is bitwise; every precision runs."""
    from warp_fvm.sim.sweep import stacked_simulation

    scenes = [load_scene(SCENES / "cantilever_traction.toml", [
        "scheme.strain=edge", f"material.young={e}", "time.duration=0.05"]) for e in (1e5, 2e5)]
    batch = stacked_simulation(scenes, cpu)
    batch.step(50)
    for i, scene in enumerate(scenes):
        alone = Simulation(scene, cpu)
        alone.step(50)
        assert np.array_equal(batch.positions(i), alone.positions())
    scene = load_scene(SCENES / "traction_release.toml", ["scheme.strain=edge",
                                                            "time.duration=0.2"])
    run_scene(scene, cpu, tmp_path / "w", outputs=OutputOptions(usd=False, plot=False))
    calls = {"n": 0}

    def stop():
        calls["n"] += 1
        return calls["n"] > 9

    run_scene(scene, cpu, tmp_path / "p", outputs=OutputOptions(usd=False, plot=False),
              control=RunControl(checkpoint_every=4, should_stop=stop))
    wf.resume_run(tmp_path / "p", cpu)
    assert (tmp_path / "w/series.csv").read_bytes() == (tmp_path / "p/series.csv").read_bytes()
    for precision in ("float32", "mixed", "float64"):
        s = Simulation(load_scene(SCENES / "cantilever_traction.toml", [
            "scheme.strain=edge", f'precision="{precision}"', "time.duration=0.05"]), cpu)
        s.step(50)
        s.check(s.diagnostics())


@pytest.mark.parametrize("law", LAWS)
def test_field_energy_equals_the_scheme_energy(cpu, law):
    model = _model(law, cells=(4, 3))
    x = model.rest @ np.array([[1.1, 0.2], [-0.1, 0.9]]).T
    x[5] += [0.02, -0.01]
    sim = Simulation.from_model(model, wf.SymplecticEuler(model), dt=1e-5)
    sim.state.x.assign(x)
    frame = sim.diagnostics()
    fields = wf.eval_fields(model, sim.state)
    assert (fields.energy * model.geometry.triangle_area).sum() == pytest.approx(
        frame.elastic, rel=1e-12)


def test_inverted_triangle_hidden_in_a_positive_edge_gradient_is_caught(cpu):
    """Fold one triangle of a fine patch: its own det F < 0 while every F_k stays positive;
    min det F (and so the check) sees it."""
    model = _model(cells=(4, 4), diagonal="right")
    x = model.rest.copy()
    t = model.triangles[12]
    centre = x[t].mean(axis=0)
    x[t[0]] = centre + 1.2 * (centre - x[t[0]])  # push one corner through the opposite side
    sim = Simulation.from_model(model, wf.SymplecticEuler(model), dt=1e-5)
    sim.state.x.assign(x)
    frame = sim.diagnostics()
    assert frame.min_det_f <= 0.0
    with pytest.raises(wf.SimulationFailure, match="inverted"):
        sim.check(frame)


def test_scene_key_and_bad_value(cpu, tmp_path, capsys):
    from warp_fvm.cli import main

    assert parse_scene(beam(scheme={"strain": "edge"})).scheme == "edge"
    assert parse_scene(beam()).scheme == "triangle"
    code = main(["run", "cantilever_traction", "--set", "scheme.strain=vertex", "--out",
                 str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "scheme.strain" in err and "'edge'" in err
    assert not (tmp_path / "o").exists()
    code = main(["run", "cantilever_traction", "--set", "scheme.strain=edge", "--assembly",
                 "gather", "--out", str(tmp_path / "g")])
    assert code == 2 and "gather" in capsys.readouterr().err
