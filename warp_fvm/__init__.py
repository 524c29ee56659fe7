"""warp_fvm: dynamic hyperelastic solids in 2D with vertex-centred finite volumes on NVIDIA Warp.

Python API::

    import warp_fvm as wf
    scene = wf.load_scene("scenes/cantilever_gravity.toml", ["material.young=1.5e5"])
    sim = wf.Simulation(scene, device="cpu")
    sim.step(100)
    x = sim.positions()              # [vertex_count, 2] numpy, metres
    frame = sim.diagnostics()        # energies, min det F, probe displacement
    result = wf.run_scene(scene, "cpu", "out/demo")   # writes demo.usd + series.csv
"""

from .errors import SceneError, SimulationFailure
from .mesh import TriMesh, build_mesh, rectangle
from .model import Model, State
from .runner import RunResult, run_scene
from .scene import Scene, load_scene, parse_scene
from .simulation import Frame, Simulation

__all__ = ["Frame", "Model", "RunResult", "Scene", "SceneError", "Simulation", "SimulationFailure",
           "State", "TriMesh", "build_mesh", "load_scene", "parse_scene", "rectangle", "run_scene"]
__version__ = "0.1.0"
