"""Static ``Model`` (topology, rest data, material, loads) and dynamic ``State`` (x, v, f).

``build_model(scene, device)`` precomputes the median-dual geometry in float64 with numpy and
uploads it once, in the scene's precision.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import warp as wp

from . import stability
from .geometry import DualGeometry, dual_geometry
from .kernels import make_kernels
from .material import lame
from .scene import Scene, material_points_nearest

SCALARS = {"float32": (wp.float32, np.float32), "float64": (wp.float64, np.float64)}


@dataclass
class State:
    """Dynamic state. Arrays of vec2 with shape [vertex_count]."""

    x: wp.array  # positions [m]
    v: wp.array  # velocities [m/s]
    f: wp.array  # force accumulator [N]; zero between steps


class Model:
    """Everything that does not change during a run, on one device.

    Attributes (device structs, see ``kernels.make_kernels``): ``elements``, ``nodes``, ``loads``.
    Host copies (float64 numpy): ``geometry``, ``rest`` [m] shape [vertex_count, 2],
    ``fixed_mask`` shape [vertex_count], ``probe`` (vertex index).
    """

    def __init__(self, scene: Scene, device=None, deterministic: bool = False):
        self.scene = scene
        self.device = wp.get_device(device)
        self.wp_scalar, self.np_scalar = SCALARS[scene.precision]
        self.k = make_kernels(self.wp_scalar, scene.material.model, deterministic)
        mesh = scene.mesh
        self.vertex_count, self.triangle_count = mesh.vertex_count, mesh.triangle_count
        self.geometry: DualGeometry = dual_geometry(mesh)
        self.rest = mesh.vertices
        self.fixed_mask = np.zeros(self.vertex_count, dtype=bool)
        for side in scene.fixed:
            self.fixed_mask[mesh.side_vertices(side)] = True
        self.probe = material_points_nearest(mesh, scene.probe)
        self.mass = scene.material.density * self.geometry.dual_area  # M_i = ρ A_i [kg]
        self.lam, self.mu = lame(scene.material.young, scene.material.poisson,
                                 scene.material.plane)
        self.elements = self._elements()
        self.nodes = self._nodes()
        self.loads = self._loads()

    # -- uploads -------------------------------------------------------------------------------
    def _array(self, values, dtype):
        return wp.array(np.ascontiguousarray(values), dtype=dtype, device=self.device)

    def _elements(self):
        k, g, s = self.k, self.geometry, self.np_scalar
        e = k.Elements()
        e.tri = self._array(self.scene.mesh.triangles, wp.vec3i)
        e.dm_inv = self._array(g.dm_inv.astype(s), k.mat22)
        e.corner = self._array(g.corner[:, 1:, :].astype(s), k.mat22)  # rows g_j, g_k
        e.area = self._array(g.triangle_area.astype(s), self.wp_scalar)
        e.lam, e.mu = self.wp_scalar(self.lam), self.wp_scalar(self.mu)
        return e

    def _nodes(self):
        k, s = self.k, self.np_scalar
        n = k.Nodes()
        inv_mass = np.where(self.fixed_mask, 0.0, 1.0 / self.mass)
        n.mass = self._array(self.mass.astype(s), self.wp_scalar)
        n.inv_mass = self._array(inv_mass.astype(s), self.wp_scalar)
        n.gravity = k.vec2(*(self.scene.gravity or (0.0, 0.0)))
        n.damping = self.wp_scalar(self.scene.damping)
        return n

    def traction_entries(self):
        """Nodal traction loads: (vertex [k], group [k], force [k, 2] N, window [groups, 2] s).

        Each edge of the side carries t·l, half to each end vertex; entries are summed per
        (group, vertex).
        """
        vertex, group, force = [], [], []
        for gi, tr in enumerate(self.scene.tractions):
            edges = self.scene.mesh.sides[tr.side]
            length = np.linalg.norm(self.rest[edges[:, 1]] - self.rest[edges[:, 0]], axis=1)
            per_vertex = np.zeros((self.vertex_count, 2))
            half = 0.5 * length[:, None] * np.asarray(tr.value)[None, :]
            np.add.at(per_vertex, edges[:, 0], half)
            np.add.at(per_vertex, edges[:, 1], half)
            used = np.flatnonzero(np.any(per_vertex != 0.0, axis=1))
            vertex.append(used)
            group.append(np.full(len(used), gi))
            force.append(per_vertex[used])
        window = np.array([[tr.start, tr.stop] for tr in self.scene.tractions]).reshape(-1, 2)
        cat = (lambda a, shape: np.concatenate(a) if a else np.zeros(shape))
        return (cat(vertex, 0).astype(np.int32), cat(group, 0).astype(np.int32),
                cat(force, (0, 2)), window)

    def external_load(self, time: float) -> np.ndarray:
        """Gravity M_i g on free vertices plus the tractions active at ``time`` [N], float64,
        shape [vertex_count, 2]."""
        load = np.zeros((self.vertex_count, 2))
        if self.scene.gravity is not None:
            load[~self.fixed_mask] = self.mass[~self.fixed_mask, None] * np.asarray(
                self.scene.gravity)
        vertex, group, force, window = self.traction_entries()
        active = (window[group, 0] <= time) & (time < window[group, 1])
        np.add.at(load, vertex[active], force[active])
        return load

    def _loads(self):
        k, s = self.k, self.np_scalar
        vertex, group, force, window = self.traction_entries()
        self.traction_count = len(vertex)
        loads = k.Loads()
        loads.vertex = self._array(vertex, wp.int32)
        loads.group = self._array(group, wp.int32)
        loads.force = self._array(force.astype(s).reshape(-1, 2), k.vec2)
        loads.window = self._array(window.astype(s).reshape(-1, 2), k.vec2)
        active = self.traction_count > 0
        loads.f_ext = wp.zeros(self.vertex_count if active else 1, dtype=k.vec2,
                               device=self.device)
        loads.f_ext_prev = wp.zeros_like(loads.f_ext)
        loads.work = wp.zeros(1, dtype=wp.float64, device=self.device)
        loads.clock = wp.zeros(1, dtype=wp.int32, device=self.device)
        loads.active = wp.int32(1 if active else 0)
        return loads

    # -- stability -----------------------------------------------------------------------------
    @functools.cached_property
    def omega_max(self) -> float:
        """Largest eigenfrequency of M⁻¹K at rest over the free vertices [rad/s]: power
        iteration (accurate) up to ``stability.POWER_ITERATION_MAX_TRIANGLES`` triangles, the
        element bound (an upper bound, so a conservative step) beyond."""
        return stability.scene_omega_max(self.scene)

    def critical_dt(self, method: str = "symplectic_euler") -> float:
        """Predicted largest stable explicit step [s] (2/ω_max for symplectic Euler)."""
        return stability.critical_dt(self.omega_max, method)

    # -- states --------------------------------------------------------------------------------
    def initial_positions(self) -> np.ndarray:
        """x(0) = origin + stretch ⊙ (X − origin); fixed vertices at X. Float64 [m]."""
        o = np.asarray(self.scene.origin)
        x = o + np.asarray(self.scene.stretch) * (self.rest - o)
        x[self.fixed_mask] = self.rest[self.fixed_mask]
        return x

    def initial_velocities(self) -> np.ndarray:
        v = np.tile(np.asarray(self.scene.velocity, dtype=np.float64), (self.vertex_count, 1))
        v[self.fixed_mask] = 0.0
        return v

    def state(self, x: np.ndarray | None = None, v: np.ndarray | None = None) -> State:
        """A new state, by default the scene's initial condition."""
        x = self.initial_positions() if x is None else x
        v = self.initial_velocities() if v is None else v
        s, vec2 = self.np_scalar, self.k.vec2
        return State(self._array(np.asarray(x, dtype=s), vec2),
                     self._array(np.asarray(v, dtype=s), vec2),
                     wp.zeros(self.vertex_count, dtype=vec2, device=self.device))
