"""warp_fvm: dynamic hyperelastic solids in 2D with vertex-centred finite volumes on NVIDIA Warp.

Python API, from a scene file::

    import warp_fvm as wf
    scene = wf.load_scene("scenes/cantilever_gravity.toml", ["material.young=1.5e5"])
    sim = wf.Simulation(scene, device="cpu")
    sim.step(100)
    x = sim.positions()              # [vertex_count, 2] numpy, metres
    frame = sim.diagnostics()        # energies, min det F, probe displacement
    result = wf.run_scene(scene, "cpu", "out/demo")   # writes demo.usd + series.csv

or without one (a ``ModelBuilder``, a ``Solver`` and your own loop)::

    builder = wf.ModelBuilder(wf.rectangle(3.0, 1.5, cells=(28, 8)),
                              wf.StVK(young=1e5, poisson=0.3, density=100.0),
                              gravity=(0.0, -9.81))
    builder.fix("left")
    model = builder.finalize("cpu")
    solver = wf.SymplecticEuler(model)
    state_0, state_1 = model.state(), model.state()
    for _ in range(1000):
        solver.step(state_0, state_1, 1e-3)
        state_0, state_1 = state_1, state_0
    fields = wf.eval_fields(model, state_0)
"""

from .core.builder import ModelBuilder, TractionLoad
from .core.diagnostics import Frame
from .core.fields import Fields, eval_fields
from .core.materials import LogNeoHookean, Linear, Material, NeoHookean, StVK
from .core.mesh import TriMesh, build_mesh, rectangle
from .core.model import Model
from .core.precision import PRECISIONS, Precision
from .core.probes import Probe, probe_at
from .core.state import Control, State
from .errors import SceneError, SimulationFailure
from .io.render import render
from .io.scene import Scene, load_scene, parse_scene
from .runtime import quiet
from .sim.runner import ExecutionOptions, OutputOptions, RunControl, RunResult, resume_run, run_scene
from .sim.simulation import Simulation
from .solvers import (RK4, GatherSymplecticEuler, ImplicitEuler, ImplicitMidpoint, NewtonOptions,
                      Solver, SymplecticEuler, Verlet, make_solver)

__all__ = ["PRECISIONS", "RK4", "Control", "ExecutionOptions", "Fields", "Frame",
           "GatherSymplecticEuler", "ImplicitEuler", "ImplicitMidpoint", "Linear",
           "LogNeoHookean", "Material", "Model", "ModelBuilder", "NeoHookean", "NewtonOptions",
           "OutputOptions", "Precision", "Probe", "RunControl", "RunResult", "Scene",
           "SceneError", "Simulation", "SimulationFailure", "Solver", "State", "StVK",
           "SymplecticEuler", "TractionLoad", "TriMesh", "Verlet", "build_mesh", "eval_fields",
           "load_scene", "make_solver", "parse_scene", "probe_at", "quiet", "rectangle",
           "render", "resume_run", "run_scene"]
__version__ = "0.1.0"
