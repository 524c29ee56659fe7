"""From a ``Scene`` (a parsed scene file) to the core objects: builder, model and solver.

The scene loader is one client of ``ModelBuilder``: mesh and material as parsed, the
``[[fixed]]`` sides, the ``[[traction]]`` loads, ``[damping]``, ``[gravity]`` and the initial
condition x(0) = origin + stretch ⊙ (X − origin), v(0) = velocity (fixed vertices at rest at
X). ``resolve`` turns ``time.dt = "auto"`` into ``integrator.safety`` × the predicted critical
step of the scene's explicit method (and ``time.usd_fps`` into the output stride of that step).
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np

from ..core import stability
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


def scene_omega_max(scene: Scene) -> float:
    """ω_max [rad/s] of the scene's body at rest (float64 numpy, no device)."""
    return stability.mesh_omega_max(scene.mesh, scene.material, fixed_mask(scene), scene.scheme)


def fundamental_omega(scene: Scene) -> float:
    """The lowest angular frequency ω_1 [rad/s] of the scene's body at rest, by Rayleigh's
    method on the static shape under its loads (gravity and every traction; a uniform downward
    load when it has none): ``stability.omega_fundamental``. float64 numpy."""
    from ..core.edges import edge_geometry, edge_stiffness_apply
    from ..core.geometry import dual_geometry

    mesh, geometry = scene.mesh, dual_geometry(scene.mesh)
    lam, mu = scene.material.lame()
    mass = scene.material.density * geometry.dual_area
    if scene.scheme == "edge":
        eg = edge_geometry(mesh.triangles, geometry)
        lk, mk = np.full(eg.edge_count, lam), np.full(eg.edge_count, mu)
        apply = (lambda u: edge_stiffness_apply(eg, lk, mk, u))
        diag = stability.stiffness_diagonal(eg.vertices, eg.grad, eg.area, lk, mk,
                                            mesh.vertex_count)
    else:
        lt, mt = np.full(mesh.triangle_count, lam), np.full(mesh.triangle_count, mu)
        apply = (lambda u: stability.stiffness_apply(geometry, mesh.triangles, lam, mu, u))
        diag = stability.stiffness_diagonal(mesh.triangles, -geometry.corner /
                                            geometry.triangle_area[:, None, None],
                                            geometry.triangle_area, lt, mt, mesh.vertex_count)
    load = np.zeros((mesh.vertex_count, 2))
    if scene.gravity is not None:
        load += mass[:, None] * np.asarray(scene.gravity)
    for tr in scene.tractions:
        edges = mesh.sides[tr.side]
        length = np.linalg.norm(mesh.vertices[edges[:, 1]] - mesh.vertices[edges[:, 0]], axis=1)
        for end in (0, 1):
            np.add.at(load, edges[:, end], 0.5 * length[:, None] * np.asarray(tr.value))
    if not np.any(load):
        load[:, 1] = -mass
    return stability.omega_fundamental(apply, diag, mass, ~fixed_mask(scene), load)


def resolve(scene: Scene) -> Scene:
    """The scene with ``time.dt = "auto"`` replaced by safety × the predicted critical step
    (unchanged if dt was given; SceneError if the duration then holds no whole step), and,
    for ``time.until_static`` without ``[damping]``, the damping c = 2 ω_1 that critically
    damps the lowest mode (``fundamental_omega``)."""
    if scene.damping_auto:
        if not scene.fixed:
            raise SceneError("needs [damping] for a free body (no lowest frequency to damp)",
                             scene.source, "time.until_static", True)
        omega = fundamental_omega(scene)
        log.info("%s: time.until_static without [damping]: c = 2 ω_1 = %.4g 1/s (lowest "
                 "frequency %.4g Hz, Rayleigh estimate)", scene.source, 2.0 * omega,
                 omega / (2.0 * np.pi))
        scene = replace(scene, damping=2.0 * omega, damping_auto=False)
    if scene.time.dt is not None:
        return scene
    if fixed_mask(scene).all():
        raise SceneError("'auto' needs a free vertex to set the step (every vertex is fixed)",
                         scene.source, "time.dt", "auto")
    omega = scene_omega_max(scene)
    dt = scene.integrator.safety * stability.critical_dt(omega, scene.integrator.method)
    if not np.isfinite(dt):
        raise SceneError("'auto' needs a free vertex to set the step (every vertex is fixed)",
                         scene.source, "time.dt", "auto")
    time = replace(scene.time, dt=dt)
    check_steps(time, scene.source)
    if time.usd_fps is not None:
        time = replace(time, output_every=stride_for_fps(dt, time.usd_fps))
    return replace(scene, time=time)


def build_model(scene: Scene, device=None, *, deterministic: bool = False):
    """The scene's ``Model`` on ``device``."""
    return builder_from_scene(scene).finalize(device, deterministic=deterministic)


def newton_options(scene: Scene) -> NewtonOptions:
    i = scene.integrator
    return NewtonOptions(tolerance=i.tolerance, max_newton=i.max_newton,
                         linear_solver=i.linear_solver, max_linear=i.max_linear,
                         preconditioner=i.preconditioner)


def scene_solver(model, scene: Scene, assembly: str = "atomic", stepping: str = "auto"):
    """The solver of the scene's ``integrator.method`` for ``model`` (``solvers.make_solver``)."""
    return make_solver(model, scene.integrator.method, assembly=assembly,
                       newton=newton_options(scene), stepping=stepping)
