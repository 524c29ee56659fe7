"""CUDA correctness (skipped where no CUDA device exists; ``python -m pytest -q`` on a GPU machine
runs them with the rest). Each test runs in a child process under the watchdog of
``cuda_watchdog.py`` and records what it launches (``launching``) first, so that a hang fails
naming the kernel, mesh and block size it hung on.

Resident against launched stepping on the GPU (``RESIDENT_ROUND_OFF``, conftest.py): both sum
the element forces with atomics in orders that differ (a shared-memory tile per block against
global memory), so they agree to round-off, not bit for bit.
"""

import numpy as np
import pytest
import warp as wp

from conftest import RESIDENT_ROUND_OFF, SCENES
from cuda_watchdog import launching
from warp_fvm import OutputOptions, Simulation, load_scene

wp.init()  # is_cuda_available needs it, at collection
pytestmark = [pytest.mark.skipif(not wp.is_cuda_available(), reason="needs a CUDA device"),
              pytest.mark.cuda]

# Meshes: 14×4 has 75 vertices and 112 triangles (one partial pass of 128 lanes), tractions
# released at 0.2 s; 50×12 has 663 vertices and 1200 triangles (several passes of 256 lanes,
# the last partial), gravity only (no tractions: the kernels' other branch).
RESIDENT_CASES = {"tractions": ("traction_release", []),
                  "no_tractions": ("cantilever_gravity", ["mesh.cells=[50,12]", "time.dt=1e-4"])}


@pytest.mark.parametrize("name", ["cantilever_traction", "traction_release", "free_compressed"])
def test_cuda_graph_matches_cpu(name):
    scene = load_scene(SCENES / f"{name}.toml", ['precision="float64"', "time.duration=0.3"])
    cpu, gpu = Simulation(scene, "cpu"), Simulation(scene, "cuda:0")
    assert gpu.use_graph
    launching(gpu)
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
    launching(sim)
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
        launching(sim, str(options))
        sim.step(sim.total_steps)
        runs.append(sim.positions())
    assert np.array_equal(runs[0], runs[1])


def test_cuda_gather_matches_cpu():
    scene = load_scene(SCENES / "traction_release.toml", ['precision="float64"',
                                                          "time.duration=0.2"])
    cpu, gpu = Simulation(scene, "cpu"), Simulation(scene, "cuda:0", assembly="gather")
    launching(gpu, "gather")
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
    launching(gpu)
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
    launching(gpu)
    for sim in (cpu, gpu):
        sim.step(sim.total_steps)
    amplitude = np.abs(cpu.positions() - cpu.model.rest).max()
    np.testing.assert_allclose(gpu.positions(), cpu.positions(), rtol=0, atol=1e-5 * amplitude)


def test_cuda_sweep_matches_single_runs():
    from warp_fvm.sim.sweep import stacked_simulation

    scenes = [load_scene(SCENES / "cantilever_traction.toml", ['precision="float64"',
              f"material.young={e}", "time.duration=0.05"]) for e in (1e5, 2e5)]
    batch = stacked_simulation(scenes, "cuda:0")
    launching(batch)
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
        launching(f"kernel: Verlet per-phase launches (no graph), Control force | mesh: 6x2 "
                  f"rectangle | device: {device}")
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
    launching(gpu)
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
    launching(batch)
    batch.step(25)
    batch.step(25)
    assert int(batch.state.clock.numpy()[0]) == 50
    for i in (0, 31, 63):
        alone = Simulation(scenes[i], "cpu")
        alone.step(50)
        np.testing.assert_allclose(batch.positions(i), alone.positions(), rtol=0, atol=1e-9)


def _resident_and_launched(scene, **resident):
    """The same scene on the GPU, block-resident (``resident``: options of the solver) and
    launched per phase (graph-replayed), each recorded before its first launch."""
    from warp_fvm.io.scene_build import build_model
    from warp_fvm.solvers import make_solver
    from warp_fvm.solvers.resident import RESIDENT

    model = build_model(scene, "cuda:0")
    solver = RESIDENT[scene.integrator.method](model, **resident)
    res = Simulation.from_model(model, solver, dt=scene.time.dt, scene=scene, name=scene.name)
    model = build_model(scene, "cuda:0")
    solver = make_solver(model, scene.integrator.method, stepping="launches")
    plain = Simulation.from_model(model, solver, dt=scene.time.dt, scene=scene, name=scene.name)
    assert res.solver.resident and not getattr(plain.solver, "resident", False)
    return res, plain


def _assert_round_off(res, plain, precision: str, steps: int) -> None:
    dx, dw = RESIDENT_ROUND_OFF[precision]
    amplitude = np.abs(plain.positions() - plain.model.rest).max()
    assert amplitude > 0
    np.testing.assert_allclose(res.positions(), plain.positions(), rtol=0, atol=dx * amplitude)
    a, b = plain.diagnostics(), res.diagnostics()
    assert b.external_work == pytest.approx(a.external_work, rel=dw, abs=1e-300)
    assert int(res.state.clock.numpy()[0]) == int(plain.state.clock.numpy()[0]) == steps


@pytest.mark.parametrize("scheme", ["triangle", "edge"])
@pytest.mark.parametrize("method", ["symplectic_euler", "verlet", "rk4"])
@pytest.mark.parametrize("precision", ["float32", "mixed", "float64"])
def test_cuda_resident_equals_launches(precision, method, scheme):
    """Resident and launched stepping on the GPU agree to ``RESIDENT_ROUND_OFF`` in each
    precision, every explicit integrator, P1 and edge strain, with tractions (switching off)
    and without."""
    for loads, (name, extra) in RESIDENT_CASES.items():
        scene = load_scene(SCENES / f"{name}.toml", [
            f'precision="{precision}"', f"integrator.method={method}", f"scheme.strain={scheme}",
            "time.duration=0.3", *extra])
        res, plain = _resident_and_launched(scene)
        for sim in (res, plain):
            launching(sim, loads)
            for n in (7, 93, 200):  # frames of odd lengths; across the release at 0.2 s
                sim.step(n)
        _assert_round_off(res, plain, precision, 300)


@pytest.mark.cuda(deadline=90)  # one resident module to compile, 300 steps
@pytest.mark.parametrize("lanes", [32, 64, 96, 128, 256])
def test_cuda_resident_block_sizes(lanes):
    """Block sizes that divide neither the 75 vertices nor the 112 triangles (masked lanes in the
    last pass, or whole idle passes) run and agree with launched stepping: the first resident
    version hung here (barrier divergence, resident_kernels' docstring)."""
    scene = load_scene(SCENES / "traction_release.toml", ['precision="float64"',
                                                          "time.duration=0.3"])
    res, plain = _resident_and_launched(scene, block_dim=lanes)
    assert res.solver.block_dim == lanes
    for sim in (res, plain):
        launching(sim)
        for n in (7, 93, 200):
            sim.step(n)
    _assert_round_off(res, plain, "float64", 300)


def test_cuda_auto_stepping_is_resident_where_measured_faster():
    """``auto`` on CUDA: resident for 14×4 (112 triangles, measured 2× faster), launches for
    50×12 (1,200 triangles, measured 2× slower resident); ``launches`` opts out."""
    scene = load_scene(SCENES / "cantilever_traction.toml")
    assert Simulation(scene, "cuda:0").solver.resident
    assert not getattr(Simulation(scene, "cuda:0", stepping="launches").solver, "resident", False)
    big = load_scene(SCENES / "cantilever_traction.toml", ["mesh.cells=[50,12]"])
    assert not getattr(Simulation(big, "cuda:0").solver, "resident", False)


def _series(folder):
    import csv

    with open(folder / "series.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def test_cuda_3d_paraview_series_holds_the_cpu_stress_of_its_positions(tmp_path):
    """``run_scene3d`` with ``vtk`` on the GPU: the last VTU's Cauchy stress is that of its own
    positions (rest + displacement) evaluated by the CPU model, to float64 round-off."""
    import meshio

    from warp_fvm.io.vtk import read_pvd
    from warp_fvm.sim.run3d import build, run_scene3d

    scene = load_scene(SCENES / "cantilever_3d.toml", ['precision="float64"',
                                                       "time.duration=0.02"])
    launching(f"3D cantilever {scene.mesh.tet_count} tets with --vtk, float64, cuda:0")
    result = run_scene3d(scene, "cuda:0", tmp_path, outputs=OutputOptions(usd=False, vtk=True))
    assert result.failure is None and result.output_error is None
    last = meshio.read(tmp_path / read_pvd(tmp_path / "cantilever_3d.pvd")[-1][1])
    sigma = last.cell_data["stress"][0].reshape(-1, 3, 3)
    cpu = build(scene, "cpu")[0].element_stress(last.points + last.point_data["displacement"])
    assert np.abs(sigma).max() > 0
    np.testing.assert_allclose(sigma, cpu, rtol=0, atol=1e-9 * np.abs(cpu).max())


@pytest.mark.parametrize("precision, atol", [("float64", 1e-9), ("mixed", 1e-4)])
def test_cuda_3d_cantilever_matches_cpu(tmp_path, precision, atol):
    """The tet path (``sim/run3d.py``: TetModel, explicit solver, chunked graphs) on the GPU
    against the CPU: same steps and frames, probe displacement and energies to round-off
    (float64), to float32 round-off growth over 0.2 s (mixed: positions kept in float32)."""
    from warp_fvm.sim.run3d import run_scene3d

    scene = load_scene(SCENES / "cantilever_3d.toml",
                       [f'precision="{precision}"', "time.duration=0.2"])
    launching(f"3D cantilever {scene.mesh.tet_count} tets, explicit, {precision}, cuda:0")
    a = run_scene3d(scene, "cpu", tmp_path / "cpu", outputs=OutputOptions(usd=False))
    b = run_scene3d(scene, "cuda:0", tmp_path / "gpu", outputs=OutputOptions(usd=False))
    assert (a.steps, a.total_steps) == (b.steps, b.total_steps) and a.dt == b.dt
    assert a.failure is None and b.failure is None
    sa, sb = _series(tmp_path / "cpu"), _series(tmp_path / "gpu")
    np.testing.assert_array_equal(sa["step"], sb["step"])
    scale = np.abs(sa["probe_uy"]).max()
    assert scale > 1e-3  # the bar bends
    for key in ("probe_ux", "probe_uy", "probe_uz"):
        np.testing.assert_allclose(sb[key], sa[key], rtol=0, atol=atol * max(scale, 1.0))
    for key in ("kinetic", "elastic", "external_work"):
        np.testing.assert_allclose(sb[key], sa[key], rtol=100 * atol, atol=atol)
