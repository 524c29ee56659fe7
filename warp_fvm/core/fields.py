"""Per-triangle fields of a state, evaluated on the device with the model's own material law.

For each triangle (F = D D0⁻¹ as in the force kernel; in the edge scheme F, Ψ, P, σ and σ_zz are
the means over the triangle's three edges of the smoothed F_k and its law, det F the triangle's
own):

    F, Ψ(F) [J/m²], P(F) [Pa], det F,
    Cauchy stress σ = P Fᵀ / det F in the plane, and out of plane (``material.plane``):
      plane strain (F_zz = 1): σ_zz from the law's ``sigma_zz`` (``materials.py``);
      plane stress: σ_zz = 0 (by assumption; λ is the reduced λ*).

von Mises stress of a 3D state (σ_yz = σ_zx = 0 for triangles):

    σ_vm = √(½[(σ_xx − σ_yy)² + (σ_yy − σ_zz)² + (σ_zz − σ_xx)²]
             + 3 (σ_xy² + σ_yz² + σ_zx²))   [Pa]

Nodal forces [N] at a frame are those that move the free vertices in the next step: the elastic
forces of the force kernel, plus gravity M_i g and the tractions active at that time
(start ≤ t < stop). Fixed vertices get zero (the wall's reaction balances them).
"""


import functools
from dataclasses import dataclass

import numpy as np
import warp as wp

from .kernels import make_kernels, module_options

#: Field name → (label, unit) of the per-triangle scalar fields that pictures can show.
FIELDS = {
    "energy": ("elastic energy density", "J/m²"),
    "von_mises": ("von Mises stress", "Pa"),
    "det_f": ("det F", "-"),
}


@functools.cache
def _field_kernel(precision, material, batched: bool):
    k = make_kernels(precision, material, batched)
    C, mat22c = k.C, k.mat22c

    @wp.kernel(module="unique", module_options=module_options())
    def triangle_fields(e: k.Elements, x: wp.array(dtype=k.vec2), F_out: wp.array(dtype=mat22c),
                        psi: wp.array(dtype=C), P_out: wp.array(dtype=mat22c),
                        sigma: wp.array(dtype=mat22c), sigma_zz: wp.array(dtype=C),
                        det: wp.array(dtype=C)):
        """F, Ψ, P, in-plane σ = P Fᵀ / J, plane-strain σ_zz and J of triangle tid."""
        tid = wp.tid()
        F = k.deformation_gradient(e, e.tri[tid], x, tid)
        lam, mu = k.lame_lam(e, tid), k.lame_mu(e, tid)
        P = k.law.pk1(F, lam, mu)
        J = wp.determinant(F)
        F_out[tid] = F
        psi[tid] = k.law.energy(F, lam, mu)
        P_out[tid] = P
        sigma[tid] = P @ wp.transpose(F) / J
        sigma_zz[tid] = k.law.sigma_zz(F, lam, mu)
        det[tid] = J

    return triangle_fields


@dataclass(frozen=True)
class Fields:
    """Per-triangle fields (float64 numpy, first axis [triangle_count]): ``F`` [T, 2, 2],
    ``energy`` Ψ [J/m²], ``P`` [T, 2, 2] Pa, ``cauchy`` [T, 3, 3] Pa, ``von_mises`` [Pa],
    ``det_f``. ``fields[name]`` reads one by name."""

    F: np.ndarray
    energy: np.ndarray
    P: np.ndarray
    cauchy: np.ndarray
    von_mises: np.ndarray
    det_f: np.ndarray

    def __getitem__(self, name: str) -> np.ndarray:
        return getattr(self, name)

    def get(self, name, default=None):
        return getattr(self, name, default) if name is not None else default

    def part(self, triangles: slice) -> "Fields":
        """The fields of a range of triangles (one variant of a stacked model)."""
        return Fields(*(getattr(self, f)[triangles] for f in self.__dataclass_fields__))


def eval_fields(model, state_or_x) -> Fields:
    """The fields of a ``State`` (or of positions x: numpy [n, 2] or a device array) with the
    model's law (see the module docstring)."""
    k, dev, T = model.k, model.device, model.triangle_count
    x = getattr(state_or_x, "x", state_or_x)
    if not isinstance(x, wp.array):
        x = wp.array(np.asarray(x, dtype=model.precision.state_np), dtype=k.vec2, device=dev)
    out = [wp.zeros(T, dtype=t, device=dev) for t in (k.mat22c, k.C, k.mat22c, k.mat22c, k.C,
                                                      k.C)]
    if model.edges is None:
        wp.launch(_field_kernel(model.precision, model.law, k.batched), T,
                  inputs=[model.elements, x, *out], device=dev)
    else:  # per triangle: means over its edges (edge_kernels.edge_fields)
        wp.launch(model.ek.edge_fields, T, inputs=[model.elements, model.edges, x, *out],
                  device=dev)
    F, psi, P, sigma, szz, J = (a.numpy().astype(np.float64) for a in out)
    cauchy = np.zeros((T, 3, 3))
    cauchy[:, :2, :2] = sigma
    strain = np.concatenate([np.full(mesh.triangle_count, m.plane == "strain") for mesh, m in
                             zip(model.meshes, model.materials)])
    cauchy[:, 2, 2] = np.where(strain, szz, 0.0)
    return Fields(F, psi, P, cauchy, von_mises(cauchy), J)


def von_mises(cauchy: np.ndarray) -> np.ndarray:
    """von Mises stress [Pa] of Cauchy stresses [T, 3, 3] (the module docstring's formula; the
    shears are the symmetric parts; tets' stresses: ``TetModel.element_stress``)."""
    sxx, syy, szz = cauchy[:, 0, 0], cauchy[:, 1, 1], cauchy[:, 2, 2]
    sxy, syz, szx = (0.5 * (cauchy[:, i, j] + cauchy[:, j, i]) for i, j in ((0, 1), (1, 2), (2, 0)))
    return np.sqrt(0.5 * ((sxx - syy) ** 2 + (syy - szz) ** 2 + (szz - sxx) ** 2)
                   + 3.0 * (sxy**2 + syz**2 + szx**2))


def nodal_forces(model, x: np.ndarray, time: float) -> np.ndarray:
    """Total force [N] on each vertex at positions x [n, 2] m and time [s], shape [n, 2]:
    elastic (the force kernel, in the model's precision) + gravity M_i g + active tractions,
    zero on fixed vertices."""
    f = model.elastic_forces(x) + model.external_load(time)
    f[model.fixed_mask] = 0.0
    return f
