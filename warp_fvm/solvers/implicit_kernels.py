"""Kernels of the implicit solvers (orchestrated in ``implicit.py``): tangent stiffness, residual,
updates. Implicit Euler and implicit midpoint, solved per step by Newton's method.

Unknown: the end-of-step positions x (x_n, v_n known). With θ = 1 (implicit Euler) or θ = ½
(implicit midpoint), the forces are taken at x_θ = x_n + θ (x − x_n), t_θ = t_n + θ Δt:

    implicit Euler     M/Δt² [(1 + cΔt)(x − x_n) − Δt v_n] = F(x_θ),       v = (x − x_n)/Δt
    implicit midpoint  M [2/Δt² + c/Δt](x − x_n) − 2M v_n/Δt = F(x_θ),   v = 2(x − x_n)/Δt − v_n

with F = f_elastic + f_traction + M g on free vertices. Written as g(x) = α M (x − x_n)
− β M v_n − F(x_θ) = 0, Newton solves J Δ = −g with J = α M + θ K(x_θ), where the tangent
stiffness K = −∂f/∂x is assembled per triangle from the material's dP (material.py):

    K_ab[:, β] = (1/A_e) dP(F; e_β g_bᵀ) g_a      (corners a, b; g the corner vectors)

into a ``warp.sparse`` BSR matrix of 2 × 2 blocks (fixed vertices: identity rows, zero
columns), and solved with ``warp.optim.linear`` CG (GMRES when CG fails, e.g. for an indefinite
StVK tangent under compression), Jacobi-preconditioned. A backtracking line search on ‖g‖ keeps
each Newton step decreasing the residual. The midpoint rule conserves the energy of a linear
material exactly (to the solver tolerance); implicit Euler dissipates it.
"""


import functools
from types import SimpleNamespace

import warp as wp

from ..core.edge_kernels import make_edge_kernels
from ..core.kernels import make_kernels, module_options


@functools.cache
def make_implicit_kernels(precision, material, batched: bool = False,
                          deterministic: bool = False) -> SimpleNamespace:
    """Kernels in the state precision (the tangent blocks are evaluated in the compute precision
    and cast)."""
    k = make_kernels(precision, material, batched, deterministic)
    S, C, vec2, mat22 = k.S, k.C, k.vec2, k.mat22
    Elements, Nodes, Loads, ControlArrays = k.Elements, k.Nodes, k.Loads, k.ControlArrays
    law = k.law
    ek = make_edge_kernels(precision, material, batched, deterministic)
    Edges = ek.Edges

    @wp.kernel(module="unique", module_options=module_options())
    def stiffness_triplets(e: Elements, nodes: Nodes, x: wp.array(dtype=vec2), theta: S,
                           rows: wp.array(dtype=int), cols: wp.array(dtype=int),
                           values: wp.array(dtype=mat22)):
        """θ K_ab for the 9 corner pairs of triangle e; zero where a or b is fixed."""
        tid = wp.tid()
        t = e.tri[tid]
        F = k.deformation_gradient(e, t, x, tid)
        lam, mu = k.lame_lam(e, tid), k.lame_mu(e, tid)
        G = e.corner[tid]
        g = wp.matrix_from_rows(-(G[0] + G[1]), G[0], G[1])  # rows g_i, g_j, g_k
        scale = C(theta) / e.area[tid]
        for b in range(3):
            gb = g[b]
            c0 = law.dpk1(F, wp.outer(k.vec2c(C(1.0), C(0.0)), gb), lam, mu)
            c1 = law.dpk1(F, wp.outer(k.vec2c(C(0.0), C(1.0)), gb), lam, mu)
            for a in range(3):
                ga = g[a]
                block = mat22(scale * wp.matrix_from_cols(c0 @ ga, c1 @ ga))
                if nodes.inv_mass[t[a]] == S(0.0) or nodes.inv_mass[t[b]] == S(0.0):
                    block = mat22()
                slot = 9 * tid + 3 * a + b
                rows[slot] = t[a]
                cols[slot] = t[b]
                values[slot] = block

    @wp.kernel(module="unique", module_options=module_options())
    def edge_stiffness_triplets(e: Elements, ed: Edges, nodes: Nodes, x: wp.array(dtype=vec2),
                                theta: S, rows: wp.array(dtype=int), cols: wp.array(dtype=int),
                                values: wp.array(dtype=mat22)):
        """Edge scheme: θ K_pq = θ A_k dP(F_k; e_β ⊗ b_q) b_p for the 16 vertex pairs of edge
        j (b_a = −(b_b + b_c + b_d)); zero where p or q is fixed."""
        j = wp.tid()
        q4 = ed.vertex[j]
        t = ed.triangle[j]
        F = ek.edge_gradient(ed, j, x)
        lam, mu = k.lame_lam(e, t), k.lame_mu(e, t)
        B = ed.grad[j]
        b = wp.matrix_from_rows(-(B[0] + B[1] + B[2]), B[0], B[1], B[2])  # rows b_a..b_d
        scale = C(theta) * ed.area[j]
        for qq in range(4):
            bq = b[qq]
            c0 = law.dpk1(F, wp.outer(k.vec2c(C(1.0), C(0.0)), bq), lam, mu)
            c1 = law.dpk1(F, wp.outer(k.vec2c(C(0.0), C(1.0)), bq), lam, mu)
            for p in range(4):
                bp = b[p]
                block = mat22(scale * wp.matrix_from_cols(c0 @ bp, c1 @ bp))
                if nodes.inv_mass[q4[p]] == S(0.0) or nodes.inv_mass[q4[qq]] == S(0.0):
                    block = mat22()
                slot = 16 * j + 4 * p + qq
                rows[slot] = q4[p]
                cols[slot] = q4[qq]
                values[slot] = block

    @wp.kernel(module="unique", module_options=module_options())
    def mass_triplets(nodes: Nodes, alpha: S, offset: int, rows: wp.array(dtype=int),
                      cols: wp.array(dtype=int), values: wp.array(dtype=mat22)):
        """α M_i I on free vertices, I on fixed ones (their rows then give Δ = 0)."""
        i = wp.tid()
        d = alpha * nodes.mass[i]
        if nodes.inv_mass[i] == S(0.0):
            d = S(1.0)
        rows[offset + i] = i
        cols[offset + i] = i
        values[offset + i] = d * wp.identity(n=2, dtype=S)

    @wp.kernel(module="unique", module_options=module_options())
    def blend(xn: wp.array(dtype=vec2), x: wp.array(dtype=vec2), theta: S,
              out: wp.array(dtype=vec2)):
        """out = x_n + θ (x − x_n)."""
        i = wp.tid()
        out[i] = xn[i] + theta * (x[i] - xn[i])

    @wp.kernel(module="unique", module_options=module_options())
    def residual(nodes: Nodes, loads: Loads, control: ControlArrays, alpha: S, beta: S,
                 x: wp.array(dtype=vec2), xn: wp.array(dtype=vec2), vn: wp.array(dtype=vec2),
                 f: wp.array(dtype=k.vec2a), f_ext: wp.array(dtype=vec2),
                 r: wp.array(dtype=vec2), size: wp.array(dtype=S)):
        """r = −g = F(x_θ) − α M (x − x_n) + β M v_n on free vertices, 0 on fixed ones;
        size = |F| + |α M (x − x_n)| + |β M v_n|, the scale that r is small against."""
        i = wp.tid()
        out = vec2()
        mag = S(0.0)
        if nodes.inv_mass[i] > S(0.0):
            m = nodes.mass[i]
            force = vec2(f[i]) + m * nodes.gravity
            if loads.active != 0:
                force = force + f_ext[i]
            if control.active != 0:
                force = force + control.force[i]
            inertia = alpha * m * (x[i] - xn[i])
            memory = beta * m * vn[i]
            out = force - inertia + memory
            mag = wp.length(force) + wp.length(inertia) + wp.length(memory)
        r[i] = out
        size[i] = mag

    @wp.kernel(module="unique", module_options=module_options())
    def axpy(x: wp.array(dtype=vec2), d: wp.array(dtype=vec2), s: S,
             out: wp.array(dtype=vec2)):
        """out = x + s d."""
        i = wp.tid()
        out[i] = x[i] + s * d[i]

    @wp.kernel(module="unique", module_options=module_options())
    def finish(nodes: Nodes, loads: Loads, control: ControlArrays, xn: wp.array(dtype=vec2),
               vn: wp.array(dtype=vec2), x: wp.array(dtype=vec2), a: S, b: S,
               f_ext: wp.array(dtype=vec2), work: wp.array(dtype=wp.float64),
               v: wp.array(dtype=vec2)):
        """v = a (x − x_n) − b v_n; W += f_ext(t_θ) · (x − x_n) (and the control's work)."""
        i = wp.tid()
        dx = x[i] - xn[i]
        v[i] = a * dx - b * vn[i]
        slot = k.node_slot(nodes, i)
        if loads.active != 0:
            fe = f_ext[i]
            if fe[0] != S(0.0) or fe[1] != S(0.0):
                wp.atomic_add(work, slot, wp.float64(wp.dot(fe, dx)))
        if control.active != 0:
            fc = control.force[i]
            if fc[0] != S(0.0) or fc[1] != S(0.0):
                wp.atomic_add(control.work, slot, wp.float64(wp.dot(fc, dx)))

    return SimpleNamespace(stiffness_triplets=stiffness_triplets,
                           edge_stiffness_triplets=edge_stiffness_triplets,
                           mass_triplets=mass_triplets,
                           blend=blend, residual=residual, axpy=axpy, finish=finish)
