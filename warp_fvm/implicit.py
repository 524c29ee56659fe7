"""Implicit Euler and implicit midpoint, solved per step by Newton's method.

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
import logging
from types import SimpleNamespace

import numpy as np
import warp as wp
import warp.optim.linear as wl
import warp.sparse as ws

from .kernels import make_kernels
from .material import material_funcs

log = logging.getLogger("warp_fvm")


@functools.cache
def make_implicit_kernels(scalar, model: str = "stvk", deterministic: bool = False):
    k = make_kernels(scalar, model, deterministic)
    law = material_funcs(scalar, model)
    vec2, mat22, Elements, Nodes = k.vec2, k.mat22, k.Elements, k.Nodes

    @wp.kernel(module="unique")
    def stiffness_triplets(e: Elements, nodes: Nodes, x: wp.array(dtype=vec2), theta: scalar,
                           rows: wp.array(dtype=int), cols: wp.array(dtype=int),
                           values: wp.array(dtype=mat22)):
        """θ K_ab for the 9 corner pairs of triangle e; zero where a or b is fixed."""
        tid = wp.tid()
        t = e.tri[tid]
        xi = x[t[0]]
        F = wp.matrix_from_cols(x[t[1]] - xi, x[t[2]] - xi) @ e.dm_inv[tid]
        G = e.corner[tid]
        g = wp.matrix_from_rows(-(G[0] + G[1]), G[0], G[1])  # rows g_i, g_j, g_k
        scale = theta / e.area[tid]
        for b in range(3):
            gb = g[b]
            c0 = law.dpk1(F, wp.outer(vec2(scalar(1.0), scalar(0.0)), gb), e.lam, e.mu)
            c1 = law.dpk1(F, wp.outer(vec2(scalar(0.0), scalar(1.0)), gb), e.lam, e.mu)
            for a in range(3):
                ga = g[a]
                block = scale * wp.matrix_from_cols(c0 @ ga, c1 @ ga)
                if nodes.inv_mass[t[a]] == scalar(0.0) or nodes.inv_mass[t[b]] == scalar(0.0):
                    block = mat22()
                slot = 9 * tid + 3 * a + b
                rows[slot] = t[a]
                cols[slot] = t[b]
                values[slot] = block

    @wp.kernel(module="unique")
    def mass_triplets(nodes: Nodes, alpha: scalar, offset: int, rows: wp.array(dtype=int),
                      cols: wp.array(dtype=int), values: wp.array(dtype=mat22)):
        """α M_i I on free vertices, I on fixed ones (their rows then give Δ = 0)."""
        i = wp.tid()
        d = alpha * nodes.mass[i]
        if nodes.inv_mass[i] == scalar(0.0):
            d = scalar(1.0)
        rows[offset + i] = i
        cols[offset + i] = i
        values[offset + i] = d * wp.identity(n=2, dtype=scalar)

    @wp.kernel(module="unique")
    def blend(xn: wp.array(dtype=vec2), x: wp.array(dtype=vec2), theta: scalar,
              out: wp.array(dtype=vec2)):
        """out = x_n + θ (x − x_n)."""
        i = wp.tid()
        out[i] = xn[i] + theta * (x[i] - xn[i])

    @wp.kernel(module="unique")
    def residual(nodes: Nodes, alpha: scalar, beta: scalar, x: wp.array(dtype=vec2),
                 xn: wp.array(dtype=vec2), vn: wp.array(dtype=vec2), f: wp.array(dtype=vec2),
                 f_ext: wp.array(dtype=vec2), active: int, r: wp.array(dtype=vec2),
                 size: wp.array(dtype=scalar)):
        """r = −g = F(x_θ) − α M (x − x_n) + β M v_n on free vertices, 0 on fixed ones;
        size = |F| + |α M (x − x_n)| + |β M v_n|, the scale that r is small against."""
        i = wp.tid()
        out = vec2()
        mag = scalar(0.0)
        if nodes.inv_mass[i] > scalar(0.0):
            m = nodes.mass[i]
            force = f[i] + m * nodes.gravity
            if active != 0:
                force = force + f_ext[i]
            inertia = alpha * m * (x[i] - xn[i])
            memory = beta * m * vn[i]
            out = force - inertia + memory
            mag = wp.length(force) + wp.length(inertia) + wp.length(memory)
        r[i] = out
        size[i] = mag

    @wp.kernel(module="unique")
    def axpy(x: wp.array(dtype=vec2), d: wp.array(dtype=vec2), s: scalar,
             out: wp.array(dtype=vec2)):
        """out = x + s d."""
        i = wp.tid()
        out[i] = x[i] + s * d[i]

    @wp.kernel(module="unique")
    def finish(xn: wp.array(dtype=vec2), vn: wp.array(dtype=vec2), x: wp.array(dtype=vec2),
               a: scalar, b: scalar, f_ext: wp.array(dtype=vec2), active: int,
               work: wp.array(dtype=wp.float64), v: wp.array(dtype=vec2)):
        """v = a (x − x_n) − b v_n; W += f_ext(t_θ) · (x − x_n); clear f_ext."""
        i = wp.tid()
        dx = x[i] - xn[i]
        v[i] = a * dx - b * vn[i]
        if active != 0:
            fe = f_ext[i]
            if fe[0] != scalar(0.0) or fe[1] != scalar(0.0):
                wp.atomic_add(work, 0, wp.float64(wp.dot(fe, dx)))
            f_ext[i] = vec2()

    return SimpleNamespace(stiffness_triplets=stiffness_triplets, mass_triplets=mass_triplets,
                           blend=blend, residual=residual, axpy=axpy, finish=finish)


class NewtonStats:
    """Counts over a run, for the summary and the log."""

    def __init__(self):
        self.steps = self.newton = self.linear = self.fallbacks = 0
        self.worst_residual = 0.0

    def __str__(self):
        per = max(self.steps, 1)
        return (f"Newton: {self.newton / per:.2f} iterations/step, {self.linear / per:.1f} linear "
                f"iterations/step, {self.fallbacks} shifted retries, worst final relative "
                f"residual {self.worst_residual:.2e}")


class ImplicitIntegrator:
    """Newton–Krylov step of implicit Euler (θ = 1) or implicit midpoint (θ = ½)."""

    explicit = False

    def __init__(self, theta: float, tolerance: float = 1e-8, max_newton: int = 25,
                 linear_solver: str = "cg", max_linear: int = 1000):
        self.theta, self.tolerance, self.max_newton = theta, tolerance, max_newton
        self.linear_solver, self.max_linear = linear_solver, max_linear
        self.stats = NewtonStats()
        self._buffers = None

    def prime(self, model, state) -> None:
        n, dev, vec2 = model.vertex_count, model.device, model.k.vec2
        self.kk = make_implicit_kernels(model.wp_scalar, model.scene.material.model)
        mk = lambda: wp.zeros(n, dtype=vec2, device=dev)  # noqa: E731
        nnz = 9 * model.triangle_count + n
        self._buffers = SimpleNamespace(
            xn=mk(), vn=mk(), xt=mk(), trial=mk(), r=mk(), d=mk(),
            size=wp.zeros(n, dtype=model.wp_scalar, device=dev),
            rows=wp.zeros(nnz, dtype=int, device=dev), cols=wp.zeros(nnz, dtype=int, device=dev),
            values=wp.zeros(nnz, dtype=model.k.mat22, device=dev),
            A=ws.bsr_zeros(n, n, model.k.mat22, device=dev))
        eps = float(np.finfo(model.np_scalar).eps)
        self._tol = max(self.tolerance, 50.0 * eps)
        # Round-off floor of ‖r‖: force evaluation error ≈ ε (λ + 2μ) |x| per vertex.
        extent = float(np.ptp(model.rest, axis=0).max())
        self._atol = 100.0 * eps * (model.lam + 2.0 * model.mu) * extent * np.sqrt(n)

    def _coefficients(self, dt: float, c: float):
        if self.theta == 1.0:
            return (1.0 + c * dt) / dt**2, 1.0 / dt, 1.0 / dt, 0.0
        return 2.0 / dt**2 + c / dt, 2.0 / dt, 2.0 / dt, 1.0  # α, β, v = a dx − b v_n

    def _residual(self, model, x, dt, alpha, beta, state) -> tuple[float, float]:
        """(‖r‖, ‖size‖) at positions x."""
        b, k, kk, s = self._buffers, model.k, self.kk, model.wp_scalar
        dev = model.device
        wp.launch(kk.blend, model.vertex_count, inputs=[b.xn, x, s(self.theta), b.xt], device=dev)
        state.f.zero_()
        wp.launch(k.elastic_forces, model.triangle_count, inputs=[model.elements, b.xt, state.f],
                  device=dev)
        wp.launch(kk.residual, model.vertex_count,
                  inputs=[model.nodes, s(alpha), s(beta), x, b.xn, b.vn, state.f,
                          model.loads.f_ext, model.loads.active, b.r, b.size], device=dev)
        return float(np.linalg.norm(b.r.numpy())), float(np.linalg.norm(b.size.numpy()))

    def step(self, model, state_in, state_out, dt: float) -> None:
        if self._buffers is None:
            self.prime(model, state_in)
        b, k, kk, s, dev = self._buffers, model.k, self.kk, model.wp_scalar, model.device
        n, m = model.vertex_count, model.triangle_count
        alpha, beta, va, vb = self._coefficients(dt, model.scene.damping)
        wp.copy(b.xn, state_in.x)
        wp.copy(b.vn, state_in.v)
        if model.traction_count:  # tractions at t_θ, held for the whole solve
            model.loads.f_ext.zero_()
            wp.launch(k.apply_tractions, model.traction_count,
                      inputs=[model.loads, s(dt), s(self.theta)], device=dev)
        x = state_out.x
        wp.launch(kk.axpy, n, inputs=[b.xn, b.vn, s(dt), x], device=dev)  # predictor x_n + Δt v_n
        norm, size = self._residual(model, x, dt, alpha, beta, state_in)
        scale = max(size, float(np.finfo(model.np_scalar).tiny))
        iterations, shift = 0, 0.0
        while norm > max(self._tol * scale, self._atol) and iterations < self.max_newton:
            iterations += 1
            # J = α M + θ K; when a Newton step fails to reduce ‖g‖ (an indefinite StVK tangent
            # far from the solution), retry with J + shift·α M (shift 1, 10, 100, ...).
            wp.launch(kk.stiffness_triplets, m, inputs=[model.elements, model.nodes, b.xt,
                      s(self.theta), b.rows, b.cols, b.values], device=dev)
            wp.launch(kk.mass_triplets, n, inputs=[model.nodes, s(alpha * (1.0 + shift)), 9 * m,
                      b.rows, b.cols, b.values], device=dev)
            ws.bsr_set_from_triplets(b.A, b.rows, b.cols, b.values)
            b.d.zero_()
            self._solve(b.A, b.r, b.d)
            step, trial = 1.0, norm
            while step >= 1.0 / 16:  # backtracking on ‖g‖
                wp.launch(kk.axpy, n, inputs=[x, b.d, s(step), b.trial], device=dev)
                trial, trial_size = self._residual(model, b.trial, dt, alpha, beta, state_in)
                if trial < (1.0 - 1e-4 * step) * norm:
                    break
                step *= 0.5
            if trial < norm:
                wp.copy(x, b.trial)
                norm, scale = trial, max(trial_size, scale)
                shift = shift / 10.0 if shift > 1.0 else 0.0
            else:
                shift = 1.0 if shift == 0.0 else 10.0 * shift
                self.stats.fallbacks += 1
                self._residual(model, x, dt, alpha, beta, state_in)  # restore r, x_θ at x
        self.stats.steps += 1
        self.stats.newton += iterations
        self.stats.worst_residual = max(self.stats.worst_residual,
                                        norm / max(scale, self._atol / self._tol))
        log.debug("implicit step: %d Newton iterations, residual %.3e (size %.3e)", iterations,
                  norm, scale)
        state_in.f.zero_()
        wp.launch(kk.finish, n, inputs=[b.xn, b.vn, x, s(va), s(vb), model.loads.f_ext,
                  model.loads.active, model.loads.work, state_out.v], device=dev)
        model.loads.clock.assign(model.loads.clock.numpy() + 1)

    def _solve(self, A, r, d) -> None:
        M = wl.preconditioner(A, "diag")
        tol = min(1e-3, 0.1 * self._tol ** 0.5)
        floor = 0.1 * self._atol  # Warp's default absolute tolerance (1e-5) would stall Newton
        solver = wl.gmres if self.linear_solver == "gmres" else wl.cg
        iters, res, atol = solver(A, r, d, tol=tol, atol=floor, maxiter=self.max_linear, M=M,
                                  use_cuda_graph=False)
        self.stats.linear += int(iters)
        if solver is wl.cg and not (float(res) <= float(atol)) :
            d.zero_()
            iters, res, atol = wl.gmres(A, r, d, tol=tol, atol=floor, maxiter=self.max_linear,
                                        M=M, use_cuda_graph=False)
            self.stats.linear += int(iters)
