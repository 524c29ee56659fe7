"""Block-resident stepping (solvers/resident.py) equals the launch-per-phase path bit for bit on
the CPU: every explicit solver, with tractions switching, damping, gravity, a Control force,
both strain schemes, stacked variants, every precision."""

import numpy as np
import pytest
import warp as wp

import warp_fvm as wf
from conftest import SCENES
from warp_fvm.io.scene_build import build_model
from warp_fvm.sim.sweep import stacked_simulation
from warp_fvm.solvers import make_solver


def _pair(scene, method):
    """Two simulations of one scene: resident and launch-per-phase."""
    out = []
    for stepping in ("resident", "launches"):
        model = build_model(scene, "cpu")
        solver = make_solver(model, method, stepping=stepping)
        out.append(wf.Simulation.from_model(model, solver, dt=scene.time.dt, scene=scene))
    assert out[0].solver.resident and not getattr(out[1].solver, "resident", False)
    return out


@pytest.mark.parametrize("method", ["symplectic_euler", "verlet", "rk4"])
@pytest.mark.parametrize("precision", ["float32", "mixed", "float64"])
def test_resident_equals_launches(cpu, method, precision):
    scene = wf.load_scene(SCENES / "traction_release.toml", [
        f'precision="{precision}"', f"integrator.method={method}", "damping.mass=0.5",
        "time.duration=0.3"])
    a, b = _pair(scene, method)
    for sim in (a, b):
        for n in (7, 10, 13, 40):  # odd lengths, and across the traction release at 0.2 s
            sim.step(n)
    for sim in (a, b):
        sim.step(230)
    assert np.array_equal(a.state.x.numpy(), b.state.x.numpy())
    assert np.array_equal(a.state.v.numpy(), b.state.v.numpy())
    assert a.diagnostics() == b.diagnostics()  # work, clock and energies too
    assert int(a.state.clock.numpy()[0]) == 300


@pytest.mark.parametrize("method", ["symplectic_euler", "verlet"])
def test_resident_edge_scheme_and_control(cpu, method):
    scene = wf.load_scene(SCENES / "cantilever_gravity.toml", [
        "scheme.strain=edge", f"integrator.method={method}", "time.duration=0.1"])
    a, b = _pair(scene, method)
    for sim in (a, b):
        control = sim.model.control()
        push = np.zeros((sim.model.vertex_count, 2))
        push[sim.model.mesh.side_vertices("right"), 0] = 5.0
        control.force.assign(push)
        sim.set_control(control)
        if method == "verlet":
            sim.solver.init_state(sim.state, control)
        sim.step(50)
        sim.step(50)
    assert np.array_equal(a.state.x.numpy(), b.state.x.numpy())
    assert a.diagnostics() == b.diagnostics()
    assert a.control.work.numpy()[0] == b.control.work.numpy()[0] != 0.0


def test_resident_stacked_variants(cpu):
    scenes = [wf.load_scene(SCENES / "cantilever_traction.toml", [
        f"material.young={e}", f"mesh.cells=[{nx},4]", "time.duration=0.05"])
        for e, nx in ((1e5, 14), (2e5, 10), (1.5e5, 20))]
    batch = stacked_simulation(scenes, cpu, stepping="resident")
    assert batch.solver.resident
    batch.step(50)
    for i, scene in enumerate(scenes):
        model = build_model(scene, "cpu")
        alone = wf.Simulation.from_model(model, make_solver(model, stepping="launches"),
                                         dt=scene.time.dt)
        alone.step(50)
        assert np.array_equal(batch.positions(i), alone.positions())
    assert int(batch.state.clock.numpy()[0]) == 50


def test_resident_two_states(cpu):
    """advance(state_in, state_out) leaves state_in as it was."""
    scene = wf.load_scene(SCENES / "traction_release.toml", ["time.duration=0.1"])
    model = build_model(scene, "cpu")
    solver = make_solver(model, stepping="resident")
    s0, s1, ref = model.state(), model.state(), model.state()
    before = s0.x.numpy().copy()
    solver.advance(s0, s1, scene.time.dt, 30)
    solver.advance(ref, ref, scene.time.dt, 30)
    assert np.array_equal(s0.x.numpy(), before) and int(s0.clock.numpy()[0]) == 0
    assert np.array_equal(s1.x.numpy(), ref.x.numpy()) and int(s1.clock.numpy()[0]) == 30
    assert s1.work.numpy()[0] == ref.work.numpy()[0]


def test_resident_is_chosen_automatically_and_refused_where_it_cannot_run(cpu):
    from warp_fvm.solvers.resident import CPU_RESIDENT

    small = build_model(wf.load_scene(SCENES / "cantilever_traction.toml"), "cpu")
    assert getattr(make_solver(small), "resident", False) == CPU_RESIDENT  # auto on the CPU
    assert make_solver(small, stepping="resident").resident
    assert not getattr(make_solver(small, stepping="launches"), "resident", False)
    big = build_model(wf.load_scene(SCENES / "cantilever_traction.toml",
                                    ["mesh.cells=[100,50]"]), "cpu")  # 5151 vertices
    assert not getattr(make_solver(big), "resident", False)
    with pytest.raises(ValueError, match="resident"):
        make_solver(big, stepping="resident")
    with pytest.raises(ValueError, match="stepping"):
        make_solver(small, stepping="fast")


def test_cuda_rule_is_resident_for_small_bodies_and_wide_sweeps():
    """``cuda_prefers_resident``: small bodies resident, large ones launched, a wide sweep of
    medium bodies resident (the measured regimes of solvers/resident.py), monotone in size."""
    from warp_fvm.solvers.resident import cuda_prefers_resident

    assert cuda_prefers_resident(112, 1) and not cuda_prefers_resident(1200, 1)
    assert cuda_prefers_resident(1200, 256) and not cuda_prefers_resident(5000, 256)
    for variants in (1, 16, 256, 4096):
        chosen = [cuda_prefers_resident(e, variants) for e in range(1, 9000, 7)]
        assert chosen == sorted(chosen, reverse=True)  # resident up to a size, then launches


def test_cli_stepping_flag(cpu, tmp_path, capsys):
    from warp_fvm.cli import main

    args = ["run", "cantilever_traction", "--no-usd", "--no-plot", "--quiet"]
    assert main(args + ["--stepping", "launches", "--out", str(tmp_path / "l")]) == 0
    assert main(args + ["--stepping", "resident", "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "l/series.csv").read_bytes() == (tmp_path / "r/series.csv").read_bytes()
    assert main(args + ["--stepping", "resident", "--set", "mesh.cells=[100,60]", "--out",
                        str(tmp_path / "big")]) == 2
    assert "--stepping" in capsys.readouterr().err and not (tmp_path / "big").exists()


COOPERATIVE = [("float64", m, s) for m in ("symplectic_euler", "verlet", "rk4")
               for s in ("triangle", "edge")] + [("float32", "symplectic_euler", "edge"),
                                                 ("mixed", "rk4", "triangle")]


@pytest.mark.parametrize("precision, method, scheme", COOPERATIVE)
def test_resident_barriers_are_uniform_in_cooperative_blocks(cpu, monkeypatch, precision, method,
                                                             scheme):
    """Every lane of a block reaches every barrier (no tile op behind a per-thread branch).

    Warp's cooperative CPU blocks (``wp.config.enable_cpu_blocks``: one fiber per lane,
    switching at each barrier) run the kernels with the lane counts of a GPU block. Block sizes
    that do not divide the 75 vertices and 112 triangles (several passes with a partial last
    one; lanes idle in a whole pass) leave lanes masked. A barrier skipped by the masked lanes
    pairs the phases of the others wrongly: the element assignment behind ``if ok`` of the
    first (hung) H100 version was off by 1 to 4 cm (32 lanes; 24 cm at 128) after 300 steps.
    The force sums run corner-major, in another order than the launch path's: the results agree
    to ``RESIDENT_ROUND_OFF`` (the bounds the GPU test uses), not bit for bit."""
    from conftest import RESIDENT_ROUND_OFF
    from warp_fvm.solvers.resident import RESIDENT

    monkeypatch.setattr(wp.config, "enable_cpu_blocks", True)
    scene = wf.load_scene(SCENES / "traction_release.toml", [
        f'precision="{precision}"', f"integrator.method={method}", f"scheme.strain={scheme}",
        "time.duration=0.3"])
    model = build_model(scene, "cpu")
    plain = wf.Simulation.from_model(model, make_solver(model, method, stepping="launches"),
                                     dt=scene.time.dt)
    for n in (7, 93, 200):
        plain.step(n)
    dx, dw = RESIDENT_ROUND_OFF[precision]
    amplitude = np.abs(plain.positions() - model.rest).max()
    for lanes in (32, 128):
        model = build_model(scene, "cpu")
        sim = wf.Simulation.from_model(model, RESIDENT[method](model, block_dim=lanes),
                                       dt=scene.time.dt)
        assert sim.solver.block_dim == lanes
        for n in (7, 93, 200):  # across the traction release at 0.2 s
            sim.step(n)
        np.testing.assert_allclose(sim.positions(), plain.positions(), rtol=0,
                                   atol=dx * amplitude)
        assert sim.diagnostics().external_work == pytest.approx(
            plain.diagnostics().external_work, rel=dw)
        assert int(sim.state.clock.numpy()[0]) == 300


def test_resident_stacked_variants_in_cooperative_blocks(cpu, monkeypatch):
    """Variants of different sizes (one block each, different pass counts per block, the same in
    each lane of a block) in 48-lane cooperative blocks equal their own launched runs."""
    from conftest import RESIDENT_ROUND_OFF

    monkeypatch.setattr(wp.config, "enable_cpu_blocks", True)
    scenes = [wf.load_scene(SCENES / "cantilever_traction.toml", [
        'precision="float64"', f"material.young={e}", f"mesh.cells=[{nx},4]",
        "time.duration=0.05"]) for e, nx in ((1e5, 14), (2e5, 10), (1.5e5, 20))]
    batch = stacked_simulation(scenes, cpu, stepping="launches")
    model = batch.model
    from warp_fvm.solvers.resident import ResidentSymplecticEuler

    resident = wf.Simulation.from_model(model, ResidentSymplecticEuler(model, block_dim=48),
                                        dt=scenes[0].time.dt)
    batch.step(50)
    resident.step(50)
    dx, _ = RESIDENT_ROUND_OFF["float64"]
    for i in range(len(scenes)):
        amplitude = np.abs(batch.positions(i) - model.rest[model.variant_slices(i)[0]]).max()
        np.testing.assert_allclose(resident.positions(i), batch.positions(i), rtol=0,
                                   atol=dx * amplitude)
    assert int(resident.state.clock.numpy()[0]) == 50
