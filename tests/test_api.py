"""The scripting API: a model built without a scene file, solvers stepped in a user's loop,
states that own their clock, Control forces, device fields from the model's own law."""

import subprocess
import sys

import numpy as np
import pytest

import warp_fvm as wf
from conftest import ROOT, beam
from warp_fvm.io.scene_build import build_model
from warp_fvm.solvers import ResidentSymplecticEuler

EXPLICIT = [wf.SymplecticEuler, wf.Verlet, wf.RK4]


def _builder(precision="float64", traction=True):
    mesh = wf.rectangle(3.0, 1.5, cells=(6, 2), origin=(0.0, -0.75))
    b = wf.ModelBuilder(mesh, wf.StVK(young=1e5, poisson=0.3, density=100.0),
                        precision=precision, gravity=(0.0, -9.81))
    b.fix("left")
    if traction:
        b.add_traction("right", (0.0, -800.0), stop=0.02)
    return b


def test_builder_equals_the_scene_file_model(cpu):
    """The same body from a builder and from a scene dict: identical device data and steps."""
    scene = wf.parse_scene(beam(traction=[{"side": "right", "value": [0.0, -800.0],
                                           "stop": 0.02}], gravity={"acceleration":
                                                                    [0.0, -9.81]}))
    a, b = build_model(scene, cpu), _builder().finalize(cpu)
    for name in ("rest", "mass", "fixed_mask", "triangles"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    sim = wf.Simulation(scene, cpu)
    sim.step(30)
    solver = wf.SymplecticEuler(b)
    s = b.state()
    for _ in range(30):
        solver.step(s, s, 1e-3)
    assert np.array_equal(s.x.numpy(), sim.state.x.numpy())


@pytest.mark.parametrize("cls", EXPLICIT + [wf.ImplicitEuler])
def test_swapping_two_states_equals_stepping_in_place(cpu, cls):
    """state_0, state_1 = state_1, state_0 (the Newton way) gives the in-place result bit for
    bit, with tractions switching off mid-run."""
    model = _builder().finalize(cpu)
    solver = cls(model)
    one = model.state()
    s0, s1 = model.state(), model.state()
    for s in (one, s0, s1):
        solver.init_state(s)
    for _ in range(25):
        solver.step(one, one, 1e-3)
        solver.step(s0, s1, 1e-3)
        s0, s1 = s1, s0
    for name in ("x", "v", "clock", "work"):
        assert np.array_equal(getattr(one, name).numpy(), getattr(s0, name).numpy()), name
    assert int(s0.clock.numpy()[0]) == 25 and s0.work.numpy()[0] != 0.0


def test_gather_solver_needs_two_states_and_matches_atomic(cpu):
    model = _builder(traction=False).finalize(cpu)
    gather, atomic = wf.GatherSymplecticEuler(model), wf.SymplecticEuler(model)
    a, b, c = model.state(), model.state(), model.state()
    with pytest.raises(ValueError):
        gather.step(a, a, 1e-3)
    for _ in range(10):
        gather.step(a, b, 1e-3)
        a, b = b, a
        atomic.step(c, c, 1e-3)
    np.testing.assert_allclose(a.x.numpy(), c.x.numpy(), rtol=0, atol=1e-12)


def test_states_do_not_share_a_clock(cpu):
    model = _builder().finalize(cpu)
    solver = wf.SymplecticEuler(model)
    a, b = model.state(), model.state()
    for _ in range(5):
        solver.step(a, a, 1e-3)
    assert int(a.clock.numpy()[0]) == 5 and int(b.clock.numpy()[0]) == 0
    assert b.work.numpy()[0] == 0.0


def test_control_force_equals_the_same_traction(cpu):
    """A Control force equal to the traction's nodal loads moves the body the same way and its
    work is the traction's work."""
    loaded = _builder(traction=True)
    loaded.variants[0].tractions[0] = wf.TractionLoad("right", (0.0, -800.0))  # forever
    with_traction = loaded.finalize(cpu)
    bare = _builder(traction=False).finalize(cpu)
    control = bare.control()
    vertex, _, force, _ = with_traction.traction_entries
    f = np.zeros((bare.vertex_count, 2))
    np.add.at(f, vertex, force)
    control.set_force(f)
    s1, s2 = with_traction.state(), bare.state()
    se1, se2 = wf.SymplecticEuler(with_traction), wf.SymplecticEuler(bare)
    for _ in range(40):
        se1.step(s1, s1, 1e-3)
        se2.step(s2, s2, 1e-3, control)
    assert np.array_equal(s1.x.numpy(), s2.x.numpy())
    assert s1.work.numpy()[0] == pytest.approx(control.work.numpy()[0], rel=1e-12)
    assert s2.work.numpy()[0] == 0.0


def test_control_in_a_simulation_counts_in_the_energy_balance(cpu):
    """The total energy K + U + G − W stays put when a script pushes the body."""
    scene = wf.parse_scene(beam(precision="float64"))
    sim = wf.Simulation(scene, cpu)
    control = sim.model.control()
    push = np.zeros((sim.model.vertex_count, 2))
    push[~sim.model.fixed_mask, 1] = 20.0
    control.force.assign(push)
    sim.set_control(control)
    start = sim.diagnostics()
    sim.step(40)
    end = sim.diagnostics()
    assert end.external_work > 0.1
    assert abs(end.total - start.total) < 0.05 * end.external_work


MATERIALS = [wf.StVK, wf.Linear, wf.NeoHookean, wf.LogNeoHookean]


@pytest.mark.parametrize("law", MATERIALS)
def test_field_energy_equals_the_kernel_energy(cpu, law):
    """eval_fields uses the model's own law: Σ Ψ_e A_e equals the diagnostics' elastic energy,
    and Ψ per triangle equals the reduction kernel's."""
    mesh = wf.rectangle(2.0, 1.0, cells=(5, 3), diagonal="alternate")
    model = wf.ModelBuilder(mesh, law(young=1e5, poisson=0.35, density=50.0),
                            precision="float64").finalize(cpu)
    rng = np.random.default_rng(5)
    x = mesh.vertices @ np.array([[1.1, 0.2], [-0.1, 0.9]]).T + rng.uniform(-0.02, 0.02,
                                                                              mesh.vertices.shape)
    sim = wf.Simulation.from_model(model, wf.SymplecticEuler(model), dt=1e-4)
    sim.state.x.assign(x)
    frame = sim.diagnostics()
    fields = wf.eval_fields(model, sim.state)
    assert (fields.energy * model.geometry.triangle_area).sum() == pytest.approx(frame.elastic,
                                                                               rel=1e-12)
    np.testing.assert_allclose(fields.energy, sim.energy_densities(), rtol=1e-12)
    np.testing.assert_allclose(fields.det_f, sim.det_f(), rtol=1e-12)


def test_log_neo_hookean_uniaxial_stress_closed_form(cpu):
    """Compressible Neo-Hookean (Bonet & Wood, eq. 6.28): a homogeneous plane-strain stretch
    F = diag(a, b) with σ_yy = 0 needs P_xx = μ (a − 1/a) + λ ln(ab)/a on the ends. At that
    state the nodal forces of the body balance those tractions exactly (interior forces vanish,
    the boundary forces equal −P N l)."""
    material = wf.LogNeoHookean(young=1e6, poisson=0.3, density=10.0)
    lam, mu = material.lame()
    a = 1.6  # 60 % stretch: far from the linear range
    lo, hi = 0.3, 1.0  # P_yy(b) = μ (b − 1/b) + λ ln(ab)/b rises through 0 on [lo, hi]
    for _ in range(200):
        b = 0.5 * (lo + hi)
        lo, hi = (b, hi) if mu * (b - 1 / b) + lam * np.log(a * b) / b < 0 else (lo, b)
    p_xx = mu * (a - 1 / a) + lam * np.log(a * b) / a
    mesh = wf.rectangle(2.0, 1.0, cells=(6, 3), diagonal="alternate")
    builder = wf.ModelBuilder(mesh, material, precision="float64")
    builder.add_traction("right", (p_xx, 0.0))
    builder.add_traction("left", (-p_xx, 0.0))
    model = builder.finalize(cpu)
    x = mesh.vertices * [a, b]
    residual = model.elastic_forces(x) + model.external_load(0.0)
    assert np.abs(residual).max() < 1e-9 * p_xx
    fields = wf.eval_fields(model, x)
    np.testing.assert_allclose(fields.P[:, 0, 0], p_xx, rtol=1e-12)
    np.testing.assert_allclose(fields.cauchy[:, 1, 1], 0.0, atol=1e-9 * p_xx)
    np.testing.assert_allclose(fields.cauchy[:, 2, 2], lam * np.log(a * b) / (a * b), rtol=1e-12)


def test_rectangle_takes_cells_and_origin_by_keyword_only():
    with pytest.raises(TypeError):
        wf.rectangle(3.0, 1.5, (100, 50))  # once silently a 1 m x 1 m mesh at (100, 50)
    m = wf.rectangle(3.0, 1.5, cells=(100, 50))
    assert m.triangle_count == 2 * 100 * 50


def test_builder_rejects_bad_input():
    mesh = wf.rectangle(1.0, 1.0, cells=(2, 2))
    with pytest.raises(TypeError):
        wf.ModelBuilder(mesh, "stvk")
    with pytest.raises(ValueError, match="poisson"):
        wf.StVK(young=1e5, poisson=0.5, density=1.0)
    b = wf.ModelBuilder(mesh, wf.StVK(young=1e5, poisson=0.3, density=1.0))
    with pytest.raises(ValueError, match="no side"):
        b.fix("wall")
    with pytest.raises(ValueError, match="window"):
        b.add_traction("right", (1.0, 0.0), start=1.0, stop=0.5)
    other = wf.ModelBuilder(mesh, wf.Linear(young=1e5, poisson=0.3, density=1.0))
    with pytest.raises(ValueError, match="material law"):
        b.add_builder(other)


@pytest.mark.parametrize("dt", [0.0, -1e-3, float("nan"), float("inf"), "1e-3", True, None])
def test_solvers_reject_a_bad_time_step(cpu, dt):
    model = _builder().finalize(cpu)
    state = model.state()
    solvers = [cls(model) for cls in (*EXPLICIT, wf.ImplicitEuler)]
    solvers.append(ResidentSymplecticEuler(model))
    for solver in solvers:
        solver.init_state(state)
        with pytest.raises(ValueError, match="dt must be a finite number"):
            solver.step(state, state, dt)
    assert np.array_equal(state.x.numpy(), model.rest)  # nothing moved


@pytest.mark.parametrize("n", [-1, 1.5, "2", True])
def test_simulation_step_rejects_a_bad_count(cpu, n):
    model = _builder().finalize(cpu)
    sim = wf.Simulation.from_model(model, wf.SymplecticEuler(model), dt=1e-4)
    with pytest.raises(ValueError, match="whole number of steps"):
        sim.step(n)
    sim.step(0)
    sim.step(np.int64(2))
    assert sim.step_count == 2


@pytest.mark.parametrize("variant", [-1, 1, 0.0, True])
def test_a_bad_variant_index_is_refused(cpu, variant):
    model = _builder().finalize(cpu)
    sim = wf.Simulation.from_model(model, wf.SymplecticEuler(model), dt=1e-4)
    for read in (sim.positions, sim.velocities, sim.fields):
        with pytest.raises(IndexError, match=r"variant must be a whole number in \[0, 0\]"):
            read(variant)
    assert sim.positions(0).shape == (model.vertex_count, 2)


@pytest.mark.parametrize("kwargs, words", [
    ({"length": float("nan")}, "length must be a finite number"),
    ({"height": 0.0}, "height must be a finite number"),
    ({"length": "3"}, "length must be a finite number"),
    ({"origin": (float("inf"), 0.0)}, "origin must be two finite numbers"),
    ({"cells": (10**6, 10**6)}, "at most 20,000,000 cells"),
])
def test_rectangle_rejects_bad_input(kwargs, words):
    args = {"length": 3.0, "height": 1.0, "cells": (2, 2), **kwargs}
    with pytest.raises(ValueError, match=words):
        wf.rectangle(args.pop("length"), args.pop("height"), **args)


def test_simulation_needs_a_scene_object():
    with pytest.raises(TypeError, match="scene must be a Scene"):
        wf.Simulation("cantilever_gravity", "cpu")


@pytest.mark.parametrize("kwargs, words", [
    ({"dt": -1e-4}, "dt must be a finite number"),
    ({"dt": float("nan")}, "dt must be a finite number"),
    ({"output_every": 0}, "output_every must be a whole number"),
    ({"output_every": 2.5}, "output_every must be a whole number"),
    ({"other_model": True}, "another model"),
])
def test_from_model_rejects_bad_input(cpu, kwargs, words):
    model = _builder().finalize(cpu)
    solver = wf.SymplecticEuler(_builder().finalize(cpu) if kwargs.pop("other_model", False)
                                else model)
    with pytest.raises(ValueError, match=words):
        wf.Simulation.from_model(model, solver, **{"dt": 1e-4, **kwargs})


def test_control_set_force_checks_the_shape(cpu):
    model = _builder().finalize(cpu)
    control = model.control()
    for bad in (np.ones((3, 2)), np.ones((model.vertex_count, 3)),
                np.full((model.vertex_count, 2), np.nan)):
        with pytest.raises(ValueError, match=f"force must be finite numbers of shape "
                                             f"\\({model.vertex_count}, 2\\)"):
            control.set_force(bad)
    assert not control.force.numpy().any()  # nothing was copied


def test_public_names_exist():
    for name in wf.__all__:
        assert hasattr(wf, name), name


@pytest.mark.parametrize("script, args", [
    ("example_cantilever.py", ["--num-frames", "4", "--cells", "6", "2"]),
    ("scene_in_code.py", ["--quick"]),
    ("tip_deflection_scan.py", ["--quick"]),
])
def test_examples_run(tmp_path, script, args):
    """Each script in examples/ runs at a tiny size."""
    out = tmp_path / "out"
    out.mkdir()
    extra = ["--out", str(out / ("scan.png" if script.startswith("tip") else "run"))]
    result = subprocess.run([sys.executable, str(ROOT / "examples" / script), *args, *extra],
                            cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    assert any(out.rglob("*")), "the example wrote nothing"
