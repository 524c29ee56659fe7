"""``TetModel``: the static data of a tetrahedral body on one device (``TetModelBuilder.finalize``).

The median-dual geometry (``geometry3d.py``) is computed in float64 with numpy and uploaded once:
D0⁻¹, the corner vectors g₁..g₃ and the volumes in the precision's compute scalar, the masses
M_i = ρ V_i and the loads in its state scalar. The kernels are those of ``kernels.py`` built for
dim 3, so the explicit solvers (``SymplecticEuler``, ``Verlet``, ``RK4``) step a ``TetModel``
unchanged: its ``State`` holds vec3 arrays.

Traction loads: each face of a loaded side carries t A, a third to each vertex. Energies
(``energies``): kinetic ½ Σ M_i |v_i|², elastic Σ_e V_e Ψ(F_e) (device), gravity −Σ M_i g · u_i
of the free vertices, the external work W of the tractions (``State.work``).

Not supported in 3D yet: stacked variants, the implicit and gather/resident solvers, the edge
scheme, ``Simulation`` and the 2D recorders (the 3D run path is ``sim/run3d.py``).
"""

from __future__ import annotations

import functools

import numpy as np
import warp as wp

from . import hostmath, stability
from .geometry3d import dual_geometry3, face_area_vectors
from .kernels import make_kernels
from .model_base import ModelBase
from .state import State

DIM = 3


class TetModel(ModelBase):
    """Static data of one tetrahedral body (module docstring).

    Host copies (float64 numpy): ``rest`` X [m] [vertex_count, 3], ``mass`` M_i [kg]
    [vertex_count], ``fixed_mask`` [vertex_count] bool (whole vertices), ``fixed_components``
    [vertex_count, 3] bool (every fixed displacement component, whole vertices included), ``tets`` [tet_count, 4], ``geometry``
    (``DualGeometry3``), ``initial_positions``/``initial_velocities`` [n, 3]. Device structs:
    ``elements``, ``nodes``, ``loads``; ``k`` the kernel namespace (``make_kernels(dim=3)``). States, controls, loads and nodal
    uploads: ``ModelBase``.
    """

    dim = DIM
    variant_count = 1

    def __init__(self, builder, device=None, deterministic: bool = False):
        part = builder.variants[0]
        self.device = wp.get_device(device)
        self.precision = builder.precision
        self.material = part.material
        self.materials = [part.material]
        self.law = type(self.material)
        self.mesh = part.mesh
        self.meshes = [part.mesh]
        self.gravity, self.damping = builder.gravity, builder.damping
        self.scheme = builder.scheme
        self.tractions = list(part.tractions)
        self.deterministic = deterministic
        self.k = make_kernels(self.precision, self.law, False, deterministic, DIM)
        self.geometry = dual_geometry3(part.mesh)
        self.tets = part.mesh.tets.astype(np.int32)
        self.vertex_count, self.tet_count = part.mesh.vertex_count, part.mesh.tet_count
        self.rest = part.mesh.vertices
        self.fixed_mask = part.fixed.copy()
        self.fixed_components = builder.fixed_components | self.fixed_mask[:, None]
        self.partly_fixed = self.fixed_components.any(axis=1) & ~self.fixed_mask
        self.mass = self.material.density * self.geometry.dual_volume  # M_i = ρ V_i [kg]
        self.lam, self.mu = self.material.lame()
        n = self.vertex_count
        self.initial_positions = (self.rest.copy() if part.positions is None
                                  else part.positions.copy())
        self.initial_velocities = (np.zeros((n, DIM)) if part.velocities is None
                                   else part.velocities.copy())
        self.initial_positions[self.fixed_components] = self.rest[self.fixed_components]
        self.initial_velocities[self.fixed_mask] = 0.0
        self.initial_velocities[self.fixed_components] = 0.0
        self.traction_entries = self._traction_entries()
        self.elements, self.nodes, self.loads = self._elements(), self._nodes(), self._loads()

    # -- host data -----------------------------------------------------------------------------
    def _variant_tractions(self):
        """(vertex offset, mesh, tractions) of the one body (``ModelBase._traction_entries``)."""
        return [(0, self.mesh, self.tractions)]

    def _side_load(self, mesh, traction) -> np.ndarray:
        """Nodal forces [N] of a traction t on its side, [mesh.vertex_count, 3]: each face
        carries t A, a third to each vertex."""
        faces = mesh.sides[traction.side]
        area = np.linalg.norm(face_area_vectors(mesh.vertices, faces), axis=1)
        per_vertex = np.zeros((mesh.vertex_count, DIM))
        third = (area / 3.0)[:, None] * np.asarray(traction.value)[None, :]
        for c in range(3):
            np.add.at(per_vertex, faces[:, c], third)
        return per_vertex

    # -- uploads -------------------------------------------------------------------------------
    def _elements(self):
        k, g, c = self.k, self.geometry, self.precision.compute_np
        e = k.Elements()
        e.tet = self._array(self.tets, wp.vec4i)
        e.dm_inv = self._array(g.dm_inv.astype(c), k.mat22c)
        e.corner = self._array(g.corner[:, 1:, :].astype(c), k.mat22c)  # rows g_1, g_2, g_3
        e.volume = self._array(g.tet_volume.astype(c), k.C)
        e.lam, e.mu = k.C(self.lam), k.C(self.mu)
        return e

    @property
    def force_count(self) -> int:
        """Threads of the elastic force kernel: one per tet."""
        return self.tet_count

    def launch_forces(self, x, f) -> None:
        """Accumulate the elastic forces of positions x (device array) into f (``State.f``):
        the solvers' force launch; RuntimeError where vertices are partly fixed (the explicit
        kernels cannot hold a single component: ``builder3d.fix_components``)."""
        if self.partly_fixed.any():
            raise RuntimeError(f"{int(self.partly_fixed.sum())} vertices have only some "
                               "components fixed (fix_components): only the static solves of "
                               "core/static3d.py honour that, not the time integrators")
        self._launch_elastic(x, f)

    def _launch_elastic(self, x, f) -> None:
        wp.launch(self.k.elastic_forces, self.tet_count, inputs=[self.elements, x, f],
                  device=self.device)

    def _positions(self, x) -> wp.array:
        """Positions [vertex_count, 3] m (device array or numpy) as a device array; ValueError
        for another shape (a kernel would read past its end)."""
        if isinstance(x, wp.array):
            if x.shape != (self.vertex_count,):
                raise ValueError(f"positions of {x.shape[0]} vertices for {self.vertex_count}")
            return x
        x = np.asarray(x, dtype=self.precision.state_np)
        if x.shape != (self.vertex_count, 3):
            raise ValueError(f"positions must be [{self.vertex_count}, 3], not {list(x.shape)}")
        return self._array(x, self.k.vec)

    def element_fields(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(Ψ(F_e) [J/m³], det F_e), float64 [tet_count] each, at positions x (device array
        or numpy)."""
        x = self._positions(x)
        psi = wp.zeros(self.tet_count, dtype=wp.float64, device=self.device)
        det = wp.zeros(self.tet_count, dtype=wp.float64, device=self.device)
        wp.launch(self.k.forces.element_fields, self.tet_count,
                  inputs=[self.elements, x, psi, det], device=self.device)
        return psi.numpy(), det.numpy()

    def element_stress(self, x) -> np.ndarray:
        """Cauchy stress σ_e = P F_eᵀ / det F_e [Pa] of each tet at positions x (device array or
        numpy), float64 [tet_count, 3, 3]."""
        x = self._positions(x)
        sigma = wp.zeros(self.tet_count, dtype=wp.mat33d, device=self.device)
        wp.launch(self.k.forces.element_stress, self.tet_count,
                  inputs=[self.elements, x, sigma], device=self.device)
        return sigma.numpy()

    def elastic_energy(self, x, *, fields=None) -> tuple[float, float]:
        """(Σ_e V_e Ψ(F_e) [J], min_e det F_e) at positions x (device array or numpy), or from
        their ``element_fields`` when given."""
        psi, det = self.element_fields(x) if fields is None else fields
        return hostmath.dot(self.geometry.tet_volume, psi), float(det.min())

    def energies(self, state: State, *, fields=None) -> dict[str, float]:
        """kinetic, elastic, gravity, work [J], total = kinetic + elastic + gravity − work, and
        min_det_f of a state (module docstring); ``fields``: its ``element_fields``, if at hand."""
        x = state.x.numpy().astype(np.float64)
        v = state.v.numpy().astype(np.float64)
        elastic, min_det = self.elastic_energy(state.x, fields=fields)
        kinetic = 0.5 * float(np.sum(self.mass[:, None] * v * v))
        gravity = 0.0
        if self.gravity is not None:
            free = ~self.fixed_mask
            gravity = -float(np.sum(self.mass[free, None] * (x[free] - self.rest[free])
                                    * np.asarray(self.gravity)))
        work = float(state.work.numpy()[0])
        return {"kinetic": kinetic, "elastic": elastic, "gravity": gravity, "work": work,
                "total": kinetic + elastic + gravity - work, "min_det_f": min_det}

    # -- stability -----------------------------------------------------------------------------
    def stiffness_apply(self, u: np.ndarray) -> np.ndarray:
        """K u [N] of the rest-state linear elasticity (σ(ε(H)) g per tet), u [n, 3] [m]."""
        return stability.stiffness_apply(self.geometry, self.tets, self.lam, self.mu, u)

    @functools.cached_property
    def omega_max(self) -> float:
        """Largest eigenfrequency of M⁻¹K at rest over the free vertices [rad/s] (power
        iteration, ``stability.omega_max_of``)."""
        return stability.omega_max_of(self.stiffness_apply, self.mass, ~self.fixed_mask,
                                      dim=DIM)

    @property
    def variant_omega_max(self) -> list[float]:
        return [self.omega_max]

    def critical_dt(self, method: str = "symplectic_euler", variant: int | None = None) -> float:
        """Predicted largest stable explicit step [s] (2/ω_max for symplectic Euler)."""
        return stability.critical_dt(self.omega_max, method)
