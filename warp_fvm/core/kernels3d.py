"""The tetrahedral element kernels: elastic forces and element diagnostics (``geometry3d.py``).

Per positive tet e = (0, 1, 2, 3), with the corner vectors g_q = −V_e ∇N_q:

    F = D D0⁻¹,  D = [x₁ − x₀ | x₂ − x₀ | x₃ − x₀],   P = P(F),
    f_q += P g_q (q = 1, 2, 3),   f₀ += −(P g₁ + P g₂ + P g₃)      (Σ_q g_q = 0)

accumulated atomically, exactly as the triangle kernels of ``kernels.py`` (which builds these
for ``make_kernels(..., dim=3)`` and owns the loads, state and control structs of both
dimensions). D is formed in the state precision and cast to the compute precision.

Diagnostics: ``element_fields`` gives Ψ(F_e) [J/m³] and det F_e per tet, ``element_stress`` the
Cauchy stress σ_e = P(F_e) F_eᵀ / det F_e [Pa] (the ParaView series, ``io/vtk.py``).
"""


from types import SimpleNamespace

import warp as wp


def tet_force_kernels(Elements, law, lame_lam, lame_mu, vec, veca, matc, options):
    """The 3D element functions and kernels for one ``Elements`` struct and law."""
    @wp.func
    def deformation_gradient(e: Elements, t: wp.vec4i, x: wp.array(dtype=vec), tid: int):
        """F = D D0⁻¹ with D = [x₁ − x₀ | x₂ − x₀ | x₃ − x₀] (D formed in the state precision)."""
        x0 = x[t[0]]
        D = wp.matrix_from_cols(x[t[1]] - x0, x[t[2]] - x0, x[t[3]] - x0)
        return matc(D) @ e.dm_inv[tid]

    @wp.func
    def tet_forces(e: Elements, x: wp.array(dtype=vec), tid: int):
        """P g₁, P g₂, P g₃ of tet tid (f₀ is minus their sum)."""
        P = law.pk1(deformation_gradient(e, e.tet[tid], x, tid), lame_lam(e, tid),
                    lame_mu(e, tid))
        g = e.corner[tid]
        return P @ g[0], P @ g[1], P @ g[2]

    @wp.kernel(module="unique", module_options=options)
    def elastic_forces(e: Elements, x: wp.array(dtype=vec), f: wp.array(dtype=veca)):
        """f_q += P g_q for the four corners of tet tid, accumulated atomically."""
        tid = wp.tid()
        t = e.tet[tid]
        f1, f2, f3 = tet_forces(e, x, tid)
        wp.atomic_add(f, t[0], veca(-(f1 + f2 + f3)))
        wp.atomic_add(f, t[1], veca(f1))
        wp.atomic_add(f, t[2], veca(f2))
        wp.atomic_add(f, t[3], veca(f3))

    @wp.kernel(module="unique", module_options=options)
    def element_fields(e: Elements, x: wp.array(dtype=vec), psi: wp.array(dtype=wp.float64),
                       det: wp.array(dtype=wp.float64)):
        """psi[e] = Ψ(F_e) [J/m³], det[e] = det F_e."""
        tid = wp.tid()
        F = deformation_gradient(e, e.tet[tid], x, tid)
        psi[tid] = wp.float64(law.energy(F, lame_lam(e, tid), lame_mu(e, tid)))
        det[tid] = wp.float64(wp.determinant(F))

    @wp.kernel(module="unique", module_options=options)
    def element_stress(e: Elements, x: wp.array(dtype=vec), sigma: wp.array(dtype=wp.mat33d)):
        """sigma[e] = P(F_e) F_eᵀ / det F_e, the Cauchy stress [Pa] (float64)."""
        tid = wp.tid()
        F = deformation_gradient(e, e.tet[tid], x, tid)
        P = law.pk1(F, lame_lam(e, tid), lame_mu(e, tid))
        sigma[tid] = wp.mat33d(P @ wp.transpose(F)) / wp.float64(wp.determinant(F))

    return SimpleNamespace(deformation_gradient=deformation_gradient, tet_forces=tet_forces,
                           elastic_forces=elastic_forces, element_fields=element_fields,
                           element_stress=element_stress)
