"""Per-triangle fields and nodal forces of a deformed mesh, for pictures and viewer files.

Per triangle e (numpy, float64), from the rest data of the model and positions x [m]:

    F   = D D0⁻¹                      deformation gradient [-], D = [x_j − x_i | x_k − x_i]
    E   = ½ (FᵀF − I)                 Green–Lagrange strain [-]
    S   = λ tr(E) I + 2μE,  P = F S   second / first Piola–Kirchhoff stress [Pa]
    Ψ   = ½ λ tr(E)² + μ E:E          elastic energy density [J/m²] (unit thickness)
    σ   = P Fᵀ / det F                in-plane Cauchy stress [Pa]

The out-of-plane Cauchy stress depends on the 2D reduction (``material.plane``):

* plane strain (F_zz = 1, E_zz = 0): S_zz = λ tr(E), so σ_zz = λ tr(E) / det F;
* plane stress: σ_zz = 0 (by assumption; λ is then the reduced λ* of the model).

von Mises stress of that 3D state (σ_xz = σ_yz = 0):

    σ_vm = √(½[(σ_xx − σ_yy)² + (σ_yy − σ_zz)² + (σ_zz − σ_xx)²] + 3 σ_xy²)   [Pa]

Nodal forces [N] at a frame are those that move the free vertices in the next step: the elastic
forces of the model's own ``elastic_forces`` kernel, plus gravity M_i g and the tractions active
at that time (start ≤ t < stop). Fixed vertices get zero (the wall's reaction balances them).
"""

from __future__ import annotations

import numpy as np

#: Field name → (label, unit) of the per-triangle scalar fields that pictures can show.
FIELDS = {
    "energy": ("elastic energy density", "J/m²"),
    "von_mises": ("von Mises stress", "Pa"),
    "det_f": ("det F", "-"),
}


def deformation_gradients(dm_inv: np.ndarray, triangles: np.ndarray,
                          x: np.ndarray) -> np.ndarray:
    """F = D D0⁻¹ per triangle: dm_inv [T, 2, 2] 1/m, triangles [T, 3], x [n, 2] m → [T, 2, 2]."""
    x = np.asarray(x, dtype=np.float64)
    xi = x[triangles[:, 0]]
    D = np.stack([x[triangles[:, 1]] - xi, x[triangles[:, 2]] - xi], axis=-1)
    return D @ dm_inv


class TriangleFields:
    """Evaluates the per-triangle fields of one model (its rest geometry and material).

    ``model`` needs ``geometry.dm_inv``, ``scene.mesh.triangles``, ``scene.material.plane``,
    ``lam`` and ``mu`` [Pa] (a ``warp_fvm.Model``).
    """

    def __init__(self, model):
        self.dm_inv = model.geometry.dm_inv
        self.triangles = model.scene.mesh.triangles
        self.lam, self.mu = float(model.lam), float(model.mu)
        self.plane_strain = model.scene.material.plane == "strain"

    def compute(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """All fields at positions x [n, 2] m: ``F`` [T, 2, 2], ``energy`` [T] J/m², ``P`` and
        ``cauchy`` [T, 3, 3] Pa (``P`` in-plane [T, 2, 2]), ``von_mises`` [T] Pa, ``det_f`` [T]."""
        F = deformation_gradients(self.dm_inv, self.triangles, x)
        eye = np.eye(2)
        E = 0.5 * (np.swapaxes(F, 1, 2) @ F - eye)
        tr = np.trace(E, axis1=1, axis2=2)
        S = self.lam * tr[:, None, None] * eye + 2.0 * self.mu * E
        P = F @ S
        energy = 0.5 * self.lam * tr**2 + self.mu * np.einsum("tij,tij->t", E, E)
        J = np.linalg.det(F)
        cauchy = np.zeros((len(F), 3, 3))
        cauchy[:, :2, :2] = P @ np.swapaxes(F, 1, 2) / J[:, None, None]
        if self.plane_strain:
            cauchy[:, 2, 2] = self.lam * tr / J
        return {"F": F, "energy": energy, "P": P, "cauchy": cauchy,
                "von_mises": von_mises(cauchy), "det_f": J}

    def field(self, name: str, x: np.ndarray) -> np.ndarray:
        """One scalar field of ``FIELDS`` at positions x [n, 2], shape [T]."""
        return self.compute(x)[name]


def von_mises(cauchy: np.ndarray) -> np.ndarray:
    """von Mises stress [Pa] of Cauchy stresses [T, 3, 3] (see the module docstring)."""
    sxx, syy, szz = cauchy[:, 0, 0], cauchy[:, 1, 1], cauchy[:, 2, 2]
    sxy = 0.5 * (cauchy[:, 0, 1] + cauchy[:, 1, 0])
    return np.sqrt(0.5 * ((sxx - syy) ** 2 + (syy - szz) ** 2 + (szz - sxx) ** 2)
                   + 3.0 * sxy**2)


def nodal_forces(model, x: np.ndarray, time: float) -> np.ndarray:
    """Total force [N] on each vertex at positions x [n, 2] m and time [s], shape [n, 2].

    Elastic (the model's kernel, in the model's precision) + gravity M_i g + active tractions,
    zero on fixed vertices.
    """
    import warp as wp

    k, dev = model.k, model.device
    xw = wp.array(np.asarray(x, dtype=model.np_scalar), dtype=k.vec2, device=dev)
    fw = wp.zeros(model.vertex_count, dtype=k.vec2, device=dev)
    wp.launch(k.elastic_forces, model.triangle_count, inputs=[model.elements, xw, fw], device=dev)
    f = fw.numpy().astype(np.float64)
    if model.scene.gravity is not None:
        f += model.mass[:, None] * np.asarray(model.scene.gravity)[None, :]
    vertex, group, force, window = model.traction_entries()
    if len(group):
        active = (window[group, 0] <= time) & (time < window[group, 1])
        np.add.at(f, vertex[active], force[active])
    f[model.fixed_mask] = 0.0
    return f
