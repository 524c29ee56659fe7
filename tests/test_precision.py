"""Precision: float32, mixed (float64 state, float32 element work) and float64 (core/precision.py)."""

import numpy as np
import pytest

from conftest import SCENES
from warp_fvm import (OutputOptions, RunControl, Simulation, load_scene, resume_run, run_scene)
from warp_fvm.io.scene_build import build_model

PRECISIONS = ["float32", "mixed", "float64"]


def _history(overrides, steps=200, every=20):
    sim = Simulation(load_scene(SCENES / "traction_release.toml", overrides), "cpu")
    out = []
    for _ in range(steps // every):
        sim.step(every)
        frame = sim.diagnostics()
        sim.check(frame)
        out.append((frame.probe_ux, frame.probe_uy, frame.total))
    return np.array(out)


@pytest.mark.parametrize("method, dt", [("symplectic_euler", 1e-3), ("verlet", 1e-3),
                                        ("rk4", 1e-3), ("implicit_euler", 5e-3),
                                        ("implicit_midpoint", 5e-3)])
def test_every_integrator_runs_in_mixed_precision_close_to_float64(cpu, method, dt):
    """Explicit: within 1e-5 of the amplitude. Implicit: Newton cannot resolve the residual
    below the float32 round-off of the element forces (relative 50 ε_float32), so within 1e-4."""
    over = [f"integrator.method={method}", f"time.dt={dt}"]
    mixed = _history(['precision="mixed"', *over], steps=100, every=10)
    double = _history(['precision="float64"', *over], steps=100, every=10)
    amplitude = np.abs(double[:, 1]).max()
    bound = 1e-4 if method.startswith("implicit") else 1e-5
    assert np.abs(mixed[:, :2] - double[:, :2]).max() < bound * amplitude


def test_gather_assembly_in_mixed_precision(cpu):
    scene = load_scene(SCENES / "traction_release.toml", ['precision="mixed"',
                                                            "time.duration=0.1"])
    a, b = Simulation(scene, cpu), Simulation(scene, cpu, assembly="gather")
    a.step(100)
    b.step(100)
    amplitude = np.abs(a.positions() - a.model.rest).max()
    np.testing.assert_allclose(a.positions(), b.positions(), rtol=0, atol=1e-6 * amplitude)


def test_mixed_state_is_float64_and_element_data_float32(cpu):
    model = build_model(load_scene(SCENES / "cantilever_gravity.toml"), cpu)
    assert model.precision.name == "mixed"  # the default
    state = model.state()
    assert state.x.numpy().dtype == np.float64 and state.f.numpy().dtype == np.float32
    assert model.elements.dm_inv.numpy().dtype == np.float32
    assert model.nodes.mass.numpy().dtype == np.float64


@pytest.mark.parametrize("precision", PRECISIONS)
def test_rest_shape_energy_is_round_off_of_the_precision(cpu, precision):
    """The rest data is computed in float64 and then cast: a body at rest has zero elastic
    energy up to the round-off of F (ε_compute per entry; float32 state adds |x| ulp / h)."""
    scene = load_scene(SCENES / "cantilever_gravity.toml", [f'precision="{precision}"'])
    sim = Simulation(scene, cpu)
    u0 = sim.diagnostics().elastic
    lam, mu = sim.model.lam, sim.model.mu
    area = sim.model.geometry.triangle_area.sum()
    eps = {"float32": 1.2e-7 * 3.0 / 0.2, "mixed": 1.2e-7, "float64": 2.2e-16}[precision]
    assert 0.0 <= u0 <= (lam + 2 * mu) * area * eps**2 * 10


@pytest.mark.parametrize("precision", PRECISIONS)
def test_checkpoint_resume_is_bitwise_in_every_precision(cpu, tmp_path, precision):
    scene = load_scene(SCENES / "traction_release.toml", [f'precision="{precision}"',
                                                            "time.duration=0.3"])
    whole = tmp_path / "whole"
    run_scene(scene, cpu, whole, outputs=OutputOptions(usd=False, plot=False))
    calls = {"n": 0}

    def stop():
        calls["n"] += 1
        return calls["n"] > 17

    part = tmp_path / "part"
    run_scene(scene, cpu, part, outputs=OutputOptions(usd=False, plot=False),
              control=RunControl(checkpoint_every=5, should_stop=stop))
    resume_run(part, cpu)
    assert (whole / "series.csv").read_bytes() == (part / "series.csv").read_bytes()


def test_batched_sweep_in_mixed_precision_equals_single_runs(cpu):
    from warp_fvm.sim.sweep import stacked_simulation

    scenes = [load_scene(SCENES / "cantilever_traction.toml",
                         [f"material.young={e}", "time.duration=0.05"]) for e in (1e5, 2e5)]
    assert scenes[0].precision == "mixed"
    batch = stacked_simulation(scenes, cpu)
    batch.step(50)
    frames = batch.frames()
    for i, scene in enumerate(scenes):
        alone = Simulation(scene, cpu)
        alone.step(50)
        v, _ = batch.model.variant_slices(i)
        assert np.array_equal(batch.positions()[v], alone.positions())
        assert frames[i] == alone.diagnostics()
