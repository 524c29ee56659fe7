"""CUDA correctness (skipped where no CUDA device exists; run on the GPU machine)."""

import numpy as np
import pytest
import warp as wp

from conftest import SCENES
from warp_fvm import Simulation, load_scene

wp.init()
pytestmark = pytest.mark.skipif(not wp.is_cuda_available(), reason="needs a CUDA device")


@pytest.mark.parametrize("name", ["cantilever_traction", "traction_release", "free_compressed"])
def test_cuda_graph_matches_cpu(name):
    scene = load_scene(SCENES / f"{name}.toml", ['precision="float64"', "time.duration=0.3"])
    cpu, gpu = Simulation(scene, "cpu"), Simulation(scene, "cuda:0")
    assert gpu.use_graph
    while cpu.step_count < cpu.total_steps:
        cpu.step(10)
        gpu.step(10)
    # Atomic accumulation order differs on the GPU: agreement to round-off, not bitwise.
    np.testing.assert_allclose(gpu.positions(), cpu.positions(), rtol=0, atol=1e-9)
    a, b = cpu.diagnostics(), gpu.diagnostics()
    assert b.total == pytest.approx(a.total, rel=1e-9, abs=1e-9)


def test_cuda_detects_inversion():
    scene = load_scene(SCENES / "crush.toml")
    sim = Simulation(scene, "cuda:0")
    from warp_fvm import SimulationFailure

    with pytest.raises(SimulationFailure, match="inverted"):
        while sim.step_count < sim.total_steps:
            sim.step(10)
            sim.check(sim.diagnostics())


@pytest.mark.parametrize("options", [dict(assembly="gather"), dict(deterministic=True)])
def test_cuda_repeats_are_bitwise_equal(options):
    """Gather assembly and Warp's deterministic mode give bit-exact repeats on the GPU."""
    scene = load_scene(SCENES / "traction_release.toml", ["mesh.cells=[100,25]", "time.dt=2e-4",
                                                          "time.duration=0.1"])
    runs = []
    for _ in range(2):
        sim = Simulation(scene, "cuda:0", **options)
        sim.step(sim.total_steps)
        runs.append(sim.positions())
    assert np.array_equal(runs[0], runs[1])


def test_cuda_gather_matches_cpu():
    scene = load_scene(SCENES / "traction_release.toml", ['precision="float64"',
                                                          "time.duration=0.2"])
    cpu, gpu = Simulation(scene, "cpu"), Simulation(scene, "cuda:0", assembly="gather")
    for sim in (cpu, gpu):
        for _ in range(7):
            sim.step(23)  # odd graph lengths: double-buffered positions swap correctly
    np.testing.assert_allclose(gpu.positions(), cpu.positions(), rtol=0, atol=1e-9)


@pytest.mark.parametrize("method", ["verlet", "rk4", "implicit_euler"])
def test_cuda_integrators_match_cpu(method):
    dt = "1e-2" if method == "implicit_euler" else "1e-3"
    scene = load_scene(SCENES / "cantilever_traction.toml", ['precision="float64"',
                       f'integrator.method="{method}"', f"time.dt={dt}", "time.duration=0.2"])
    cpu, gpu = Simulation(scene, "cpu"), Simulation(scene, "cuda:0")
    for sim in (cpu, gpu):
        sim.step(sim.total_steps)
    np.testing.assert_allclose(gpu.positions(), cpu.positions(), rtol=0, atol=1e-7)


@pytest.mark.parametrize("method", ["symplectic_euler", "verlet", "rk4"])
def test_cuda_mixed_precision_matches_cpu(method):
    """Mixed precision (float64 state, float32 element work) on the GPU agrees with the CPU to
    the round-off of float32 forces summed in another order."""
    scene = load_scene(SCENES / "traction_release.toml", ['precision="mixed"',
                       f'integrator.method="{method}"', "time.duration=0.2"])
    cpu, gpu = Simulation(scene, "cpu"), Simulation(scene, "cuda:0")
    for sim in (cpu, gpu):
        sim.step(sim.total_steps)
    amplitude = np.abs(cpu.positions() - cpu.model.rest).max()
    np.testing.assert_allclose(gpu.positions(), cpu.positions(), rtol=0, atol=1e-5 * amplitude)


def test_cuda_sweep_matches_single_runs():
    from warp_fvm.sim.sweep import stacked_simulation

    scenes = [load_scene(SCENES / "cantilever_traction.toml", ['precision="float64"',
              f"material.young={e}", "time.duration=0.05"]) for e in (1e5, 2e5)]
    batch = stacked_simulation(scenes, "cuda:0")
    batch.step(50)
    for i, scene in enumerate(scenes):
        alone = Simulation(scene, "cpu")
        alone.step(50)
        v, _ = batch.model.variant_slices(i)
        np.testing.assert_allclose(batch.positions()[v], alone.positions(), rtol=0, atol=1e-9)


def test_cuda_control_force_and_state_swapping():
    import warp_fvm as wf

    mesh = wf.rectangle(3.0, 1.5, cells=(6, 2))
    b = wf.ModelBuilder(mesh, wf.StVK(young=1e5, poisson=0.3, density=100.0), precision="float64")
    b.fix("left")
    results = []
    for device in ("cpu", "cuda:0"):
        model = b.finalize(device)
        solver, control = wf.Verlet(model), model.control()
        f = np.zeros((model.vertex_count, 2))
        f[mesh.side_vertices("right"), 1] = -100.0
        control.force.assign(f)
        s0, s1 = model.state(), model.state()
        solver.init_state(s0, control)
        solver.init_state(s1, control)
        for _ in range(40):
            solver.step(s0, s1, 1e-3, control)
            s0, s1 = s1, s0
        results.append((s0.x.numpy(), control.work.numpy()[0]))
    np.testing.assert_allclose(results[1][0], results[0][0], rtol=0, atol=1e-10)
    assert results[1][1] == pytest.approx(results[0][1], rel=1e-9)


@pytest.mark.parametrize("method", ["symplectic_euler", "verlet", "rk4"])
@pytest.mark.parametrize("scheme", ["triangle", "edge"])
def test_cuda_resident_matches_cpu(method, scheme):
    """Block-resident stepping on the GPU (one block, forces in shared memory) agrees with the
    CPU launch path to round-off, tractions switching off mid-run."""
    scene = load_scene(SCENES / "traction_release.toml", ['precision="float64"',
                       f"integrator.method={method}", f"scheme.strain={scheme}",
                       "time.duration=0.3"])
    cpu = Simulation(scene, "cpu", stepping="launches")
    gpu = Simulation(scene, "cuda:0", stepping="resident")
    assert gpu.solver.resident
    for sim in (cpu, gpu):
        for n in (7, 93, 100, 100):
            sim.step(n)
    np.testing.assert_allclose(gpu.positions(), cpu.positions(), rtol=0, atol=1e-9)
    a, b = cpu.diagnostics(), gpu.diagnostics()
    assert b.external_work == pytest.approx(a.external_work, rel=1e-9)
    assert int(gpu.state.clock.numpy()[0]) == 300


def test_cuda_resident_sweep_of_many_blocks():
    """64 variants (64 blocks) in one resident launch per frame equal their CPU runs."""
    from warp_fvm.sim.sweep import stacked_simulation

    scenes = [load_scene(SCENES / "cantilever_traction.toml", ['precision="float64"',
              f"material.young={1e5 * (1 + 0.01 * i)}", "time.duration=0.05"])
              for i in range(64)]
    batch = stacked_simulation(scenes, "cuda:0", stepping="resident")
    batch.step(25)
    batch.step(25)
    assert int(batch.state.clock.numpy()[0]) == 50
    for i in (0, 31, 63):
        alone = Simulation(scenes[i], "cpu")
        alone.step(50)
        np.testing.assert_allclose(batch.positions(i), alone.positions(), rtol=0, atol=1e-9)
