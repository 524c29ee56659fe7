"""From a ``Scene`` (a parsed scene file) to the core objects: builder, model and solver.

The scene loader is one client of ``ModelBuilder``: mesh and material as parsed, the
``[[fixed]]`` sides, the ``[[traction]]`` loads, ``[damping]``, ``[gravity]`` and the initial
condition x(0) = origin + stretch ⊙ (X − origin), v(0) = velocity (fixed vertices at rest at
X). ``resolve`` turns ``time.dt = "auto"`` into ``integrator.safety`` × the predicted critical
step of the scene's explicit method (and ``time.usd_fps`` into the output stride of that step).

One pass: ``prepare`` builds the ``ModelBuilder``, finalizes it (the rest geometry is computed
there, once) and resolves the scene from that model; the critical step and the lowest frequency
are the model's own (``Model.critical_dt``, ``Model.fundamental_omega``), so nothing here
recomputes the geometry or the stability estimate.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np

from ..core.builder import ModelBuilder
from ..errors import SceneError
from ..solvers import NewtonOptions, make_solver
from .scene import Scene, check_steps, stride_for_fps

log = logging.getLogger("warp_fvm")


def builder_from_scene(scene: Scene) -> ModelBuilder:
    """A ``ModelBuilder`` holding the scene's body, loads and initial condition."""
    builder = ModelBuilder(scene.mesh, scene.material, precision=scene.precision,
                           gravity=scene.gravity, damping=scene.damping, scheme=scene.scheme)
    for side in scene.fixed:
        builder.fix(side)
    for tr in scene.tractions:
        builder.add_traction(tr.side, tr.value, start=tr.start, stop=tr.stop)
    o = np.asarray(scene.origin)
    builder.set_initial(positions=o + np.asarray(scene.stretch) * (scene.mesh.vertices - o),
                        velocities=np.asarray(scene.velocity, dtype=np.float64))
    return builder


def fixed_mask(scene: Scene) -> np.ndarray:
    """[vertex_count] bool: the vertices of the scene's fixed sides."""
    mask = np.zeros(scene.mesh.vertex_count, dtype=bool)
    for side in scene.fixed:
        mask[scene.mesh.side_vertices(side)] = True
    return mask


def prepare(scene: Scene, device=None, *, deterministic: bool = False):
    """``(scene, model)`` in one pass: the scene's ``Model`` on ``device``
    (``builder_from_scene(scene).finalize``, which computes the rest geometry once), then the
    scene resolved from that model (``resolve``) and the model given the damping it chose."""
    model = build_model(scene, device, deterministic=deterministic)
    scene = resolve(scene, model)
    if scene.damping != model.damping:
        model.set_damping(scene.damping)
    return scene, model


def no_free_vertex(source) -> SceneError:
    """The error of ``time.dt = "auto"`` on a body whose every vertex is fixed (2D and 3D)."""
    return SceneError("'auto' needs a free vertex to set the step (every vertex is fixed)",
                      source, "time.dt", "auto")


def resolve(scene: Scene, model=None) -> Scene:
    """The scene with ``time.dt = "auto"`` replaced by safety × the predicted critical step
    of the scene's explicit method, ``model.critical_dt`` (unchanged if dt was given;
    SceneError if the duration then holds no whole step), and, for ``time.until_static``
    without ``[damping]``, the damping c = 2 ω_1 that critically damps the lowest mode
    (``model.fundamental_omega``). ``model``: the scene's finalized ``Model`` (``prepare``),
    built on the CPU when not given and something needs resolving."""
    if not scene.damping_auto and scene.time.dt is not None:
        return scene
    if scene.damping_auto and not scene.fixed:
        raise SceneError("needs [damping] for a free body (no lowest frequency to damp)",
                         scene.source, "time.until_static", True)
    if model is None:
        model = build_model(scene, "cpu")
    if scene.damping_auto:
        omega = model.fundamental_omega
        log.info("%s: time.until_static without [damping]: c = 2 ω_1 = %.4g 1/s (lowest "
                 "frequency %.4g Hz, Rayleigh estimate)", scene.source, 2.0 * omega,
                 omega / (2.0 * np.pi))
        scene = replace(scene, damping=2.0 * omega, damping_auto=False)
    if scene.time.dt is not None:
        return scene
    every_vertex_fixed = no_free_vertex(scene.source)
    if model.fixed_mask.all():
        raise every_vertex_fixed
    dt = scene.integrator.safety * model.critical_dt(scene.integrator.method)
    if not np.isfinite(dt):
        raise every_vertex_fixed
    time = replace(scene.time, dt=dt)
    check_steps(time, scene.source)
    if time.usd_fps is not None:
        time = replace(time, output_every=stride_for_fps(dt, time.usd_fps))
    return replace(scene, time=time)


def build_model(scene: Scene, device=None, *, deterministic: bool = False):
    """The scene's ``Model`` on ``device`` (its rest geometry computed once, in ``finalize``)."""
    return builder_from_scene(scene).finalize(device, deterministic=deterministic)


def scene_omega_max(scene: Scene) -> float:
    """ω_max [rad/s] of the scene's body at rest, for a caller without its model: that of
    ``build_model(scene, "cpu")`` (float64 numpy; where a model exists, ``model.omega_max``)."""
    return build_model(scene, "cpu").omega_max


def fundamental_omega(scene: Scene) -> float:
    """ω_1 [rad/s] of the scene's body at rest, for a caller without its model: that of
    ``build_model(scene, "cpu")`` (``Model.fundamental_omega``, Rayleigh's method)."""
    return build_model(scene, "cpu").fundamental_omega


def newton_options(scene: Scene) -> NewtonOptions:
    i = scene.integrator
    return NewtonOptions(tolerance=i.tolerance, max_newton=i.max_newton,
                         linear_solver=i.linear_solver, max_linear=i.max_linear,
                         preconditioner=i.preconditioner)


def scene_solver(model, scene: Scene, assembly: str = "atomic", stepping: str = "auto"):
    """The solver of the scene's ``integrator.method`` for ``model`` (``solvers.make_solver``)."""
    return make_solver(model, scene.integrator.method, assembly=assembly,
                       newton=newton_options(scene), stepping=stepping)
