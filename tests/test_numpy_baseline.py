"""The numpy baseline (benchmarks/numpy_baseline.py) follows the simulator step for step."""

import sys

import numpy as np

from conftest import ROOT, beam
from warp_fvm import Simulation, parse_scene
from warp_fvm.core.geometry import dual_geometry

sys.path.insert(0, str(ROOT / "benchmarks"))
import numpy_baseline  # noqa: E402


def _scene():
    """Gravity, a traction switched on and off inside the run, the left side fixed; float64."""
    return parse_scene(beam(mesh__cells=[8, 3], mesh__diagonal="alternate",
                            gravity={"acceleration": [0.0, -9.81]},
                            traction=[{"side": "right", "value": [300.0, -2000.0],
                                       "start": 0.02, "stop": 0.15}],
                            initial={"stretch": [1.01, 0.99]}))


def test_corner_vectors_match_dual_geometry():
    scene = _scene()
    g = dual_geometry(scene.mesh).corner[:, 1:, :]
    np.testing.assert_allclose(numpy_baseline.NumpyFVM(scene).g, g, rtol=0, atol=1e-14)


def test_same_positions_as_simulation(cpu):
    scene = _scene()
    steps = 200
    sim = Simulation(scene, cpu)
    sim.step(steps)
    x, v = numpy_baseline.run(scene, steps)
    assert np.abs(x - scene.mesh.vertices).max() > 1e-3  # it moved
    np.testing.assert_allclose(x, sim.positions(), rtol=0, atol=1e-10)
    np.testing.assert_allclose(v, sim.velocities(), rtol=0, atol=1e-9)
