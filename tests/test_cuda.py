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
