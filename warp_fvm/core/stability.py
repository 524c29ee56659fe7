"""Critical time step of the explicit step, from the highest eigenfrequency of M⁻¹K.

Linearising the scheme at the rest state (F = I) gives small-strain elasticity: with the
displacement gradient H = D_u D0⁻¹ per triangle, ε = ½(H + Hᵀ), σ = λ tr(ε) I + 2μ ε, the nodal
force is f_i = σ g_i (the clever rewrite with P ≈ σ), so K u = −f(u). Symplectic Euler on
M ü = −K u is stable iff Δt ω_max ≤ 2, where ω_max² is the largest eigenvalue of M⁻¹K over the
free vertices.

``omega_max`` runs power iteration on the symmetric form M^{-½} K M^{-½} (matrix-free, float64
numpy); its Rayleigh quotient converges to ω_max² from below. ``element_bound`` gives the
classical upper bound max_e ω_e (each triangle alone with its lumped masses ρA_e/3).

The estimates of a body read its finalized ``Model`` (``variant_omega_max``,
``fundamental_omega``, ``rest_diagonal``): the rest geometry is computed once, by
``ModelBuilder.finalize``, and never again here.
"""

from __future__ import annotations

import numpy as np

from . import hostmath
from .edges import edge_stiffness_apply
from .geometry import DualGeometry


def stiffness_apply(geometry, elements: np.ndarray, lam: float, mu: float,
                    u: np.ndarray) -> np.ndarray:
    """K u [N] for displacements u [m], shape [vertex_count, d] (rest-state linear elasticity)
    of simplices ``elements`` [m, d + 1] (triangles, d = 2, or tets, d = 3) with the rest data
    ``geometry.dm_inv`` [m, d, d] and ``geometry.corner`` [m, d + 1, d]: H = D_u D0⁻¹,
    ε = ½(H + Hᵀ), σ = λ tr ε I + 2μ ε, f_c = σ g_c."""
    d = u.shape[1]
    u0 = u[elements[:, 0]]
    Du = np.stack([u[elements[:, q]] - u0 for q in range(1, d + 1)], axis=-1)
    H = hostmath.matmul(Du, geometry.dm_inv)
    eps = 0.5 * (H + np.swapaxes(H, 1, 2))
    tr = eps[:, 0, 0] + eps[:, 1, 1]
    for q in range(2, d):
        tr = tr + eps[:, q, q]
    sigma = 2.0 * mu * eps
    for q in range(d):
        sigma[:, q, q] += lam * tr
    f = hostmath.matmul(geometry.corner, np.swapaxes(sigma, 1, 2))  # f_c = σ g_c, [m, d + 1, d]
    flat = elements.ravel()
    n = len(u)
    return -np.stack([np.bincount(flat, f[:, :, q].ravel(), n) for q in range(d)], axis=1)


def omega_max(geometry: DualGeometry, triangles: np.ndarray, lam: float, mu: float,
              mass: np.ndarray, free: np.ndarray, iterations: int = 300, rtol: float = 1e-6,
              seed: int = 0) -> float:
    """Largest angular eigenfrequency ω_max [rad/s] of M⁻¹K (the triangle scheme) restricted
    to the free vertices."""
    return omega_max_of(lambda u: stiffness_apply(geometry, triangles, lam, mu, u), mass, free,
                        iterations, rtol, seed)


def omega_max_of(apply, mass: np.ndarray, free: np.ndarray, iterations: int = 300,
                 rtol: float = 1e-6, seed: int = 0, dim: int = 2) -> float:
    """ω_max [rad/s] of M⁻¹K for a stiffness ``apply(u) -> K u`` [N] (u of shape
    [vertex_count, dim]), by power iteration on M^{-½} K M^{-½} over the free vertices."""
    if not np.any(free):
        return 0.0  # nothing moves: no bound on the step (critical_dt: inf)
    rng = np.random.default_rng(seed)
    s = np.where(free, 1.0 / np.sqrt(np.where(free, mass, 1.0)), 0.0)[:, None]  # M^{-½}, 0 fixed
    y = rng.standard_normal((len(mass), dim)) * (s > 0)
    y /= hostmath.norm(y)
    value = 0.0
    for _ in range(iterations):
        z = s * apply(s * y)
        new = hostmath.dot(y, z)  # Rayleigh quotient of the unit vector y
        norm = hostmath.norm(z)
        if norm == 0.0:
            return 0.0
        y = z / norm
        if abs(new - value) <= rtol * abs(new):
            value = new
            break
        value = new
    return float(np.sqrt(max(value, 0.0)))


def element_bound(geometry: DualGeometry, lam: float, mu: float, density: float,
                  chunk: int = 100_000) -> float:
    """max_e ω_e [rad/s]: an upper bound of ω_max (Irons' element eigenvalue theorem),
    computed ``chunk`` triangles at a time to bound memory."""
    best = 0.0
    for start in range(0, len(geometry.triangle_area), chunk):
        part = slice(start, start + chunk)
        g = DualGeometry(geometry.triangle_area[part], geometry.dual_area,
                         geometry.dm_inv[part], geometry.corner[part])
        m = len(g.triangle_area)
        # Element stiffness from the linear map u_e (6) → forces (6), column by column.
        K = np.zeros((m, 6, 6))
        tri = np.arange(3 * m).reshape(m, 3)
        for col in range(6):
            u = np.zeros((3 * m, 2))
            u[tri[:, col // 2], col % 2] = 1.0
            K[:, :, col] = stiffness_apply(g, tri, lam, mu, u)[tri].reshape(m, 6)
        lumped = density * g.triangle_area / 3.0
        eig = np.linalg.eigvalsh(0.5 * (K + np.swapaxes(K, 1, 2)))[:, -1] / lumped
        best = max(best, float(eig.max()))
    return hostmath.significant(float(np.sqrt(best)))  # eigvalsh is LAPACK: see hostmath


def rest_operator(geometry: DualGeometry, triangles: np.ndarray, lam: float, mu: float,
                  edges=None):
    """The map u ↦ K u [N] of one body at rest (λ, μ [Pa]): the triangle scheme's
    ``stiffness_apply``, or with ``edges`` (an ``edges.EdgeGeometry``) the edge-smoothed one's."""
    if edges is None:
        return lambda u: stiffness_apply(geometry, triangles, lam, mu, u)
    lam_k, mu_k = np.full(edges.edge_count, lam), np.full(edges.edge_count, mu)
    return lambda u: edge_stiffness_apply(edges, lam_k, mu_k, u)


def variant_omega_max(model, i: int) -> float:
    """ω_max [rad/s] of variant i of a finalized ``Model`` at rest, from the model's own
    geometry (``variant_geometry``, ``variant_edge_geometry``): power iteration up to
    ``POWER_ITERATION_MAX_TRIANGLES`` triangles, the element bound (conservative) beyond. The
    edge scheme iterates the edge-smoothed stiffness, which is softer than the triangle one
    (its bound is the triangle element bound). float64 numpy."""
    geometry, mesh, material = model.variant_geometry[i], model.meshes[i], model.materials[i]
    lam, mu = material.lame()
    if mesh.triangle_count > POWER_ITERATION_MAX_TRIANGLES:
        return element_bound(geometry, lam, mu, material.density)
    apply = rest_operator(geometry, mesh.triangles, lam, mu, model.variant_edge_geometry(i))
    mass = material.density * geometry.dual_area
    return omega_max_of(apply, mass, ~model.fixed_mask[model.variant_slices(i)[0]])


def rest_diagonal(model) -> np.ndarray:
    """K_ii,dd [N/m] of a ``Model`` at rest, shape [vertex_count, 2] (``stiffness_diagonal``
    over its triangles, or in the edge scheme over its edge domains: Σ_k A_k ((λ + μ) b_q,d² +
    μ |b_q|²) over the edges of vertex q)."""
    if model.edge_geometry is None:
        area = model.geometry.triangle_area
        grad = -model.geometry.corner / area[:, None, None]  # ∇N = −g / A, [T, 3, 2]
        lam, mu, vertices = model.lam_e, model.mu_e, model.triangles
    else:
        eg = model.edge_geometry
        area, grad, vertices = eg.area, eg.grad, eg.vertices
        lam, mu = model.lam_e[eg.triangle], model.mu_e[eg.triangle]
    return stiffness_diagonal(vertices, grad, area, lam, mu, model.vertex_count)


def fundamental_omega(model) -> float:
    """The lowest angular frequency ω_1 [rad/s] of a one-variant ``Model`` at rest, by
    Rayleigh's method (``omega_fundamental``) on the static shape under its loads: gravity on
    every vertex and every traction at once (``Model.traction_entries``), or a uniform downward
    load when it has none. float64 numpy."""
    if model.variant_count != 1:
        raise ValueError("the fundamental frequency is that of a model of one variant")
    apply = rest_operator(model.geometry, model.mesh.triangles, model.lam, model.mu,
                          model.edge_geometry)
    load = np.zeros((model.vertex_count, 2))
    if model.gravity is not None:
        load += model.mass[:, None] * np.asarray(model.gravity)
    vertex, _, force, _ = model.traction_entries
    np.add.at(load, vertex, force)
    if not np.any(load):
        load[:, 1] = -model.mass
    return omega_fundamental(apply, rest_diagonal(model), model.mass, ~model.fixed_mask, load)


def stiffness_diagonal(vertices: np.ndarray, grad: np.ndarray, area: np.ndarray,
                       lam: np.ndarray, mu: np.ndarray, n: int) -> np.ndarray:
    """Diagonal of the rest stiffness [N/m], shape [n, 2]: K_qq,dd = Σ_e A_e ((λ + μ) b_q,d² +
    μ |b_q|²) over the elements e (triangles, or edge domains) with vertices [E, m], shape
    gradients b [E, m, 2] (∇N = −g/A for a triangle), areas A [E] and λ, μ per element."""
    k = area[:, None, None] * ((lam + mu)[:, None, None] * grad**2 +
                               (mu[:, None] * np.sum(grad**2, axis=2))[:, :, None])
    out = np.zeros((n, 2))
    for d in range(2):
        out[:, d] = np.bincount(vertices.ravel(), k[:, :, d].ravel(), n)
    return out


def omega_fundamental(apply, diagonal: np.ndarray, mass: np.ndarray, free: np.ndarray,
                      load: np.ndarray, rtol: float = 1e-8, max_iterations: int = 200_000
                      ) -> float:
    """The lowest angular frequency [rad/s] by Rayleigh's method: solve K u = f for the load f
    [n, 2] (Jacobi-preconditioned CG over the free vertices, ``apply(u) -> K u``), then
    ω² = uᵀ K u / uᵀ M u = uᵀ f / Σ M |u|², an upper bound of ω_min² that is close when the
    static shape resembles the first mode (a cantilever under its weight: within 1 %)."""
    mask = np.asarray(free)[:, None].astype(float)
    b = load * mask
    inv = np.where(mask > 0, 1.0 / np.maximum(diagonal, np.finfo(float).tiny), 0.0)
    u = np.zeros_like(b)
    r = b.copy()
    z = inv * r
    p = z.copy()
    rz = hostmath.dot(r, z)
    stop = rtol * hostmath.norm(b)
    for _ in range(max_iterations):
        if hostmath.norm(r) <= stop:
            break
        q = apply(p) * mask
        alpha = rz / hostmath.dot(p, q)
        u += alpha * p
        r -= alpha * q
        z = inv * r
        rz, old = hostmath.dot(r, z), rz
        p = z + (rz / old) * p
    energy = hostmath.dot(u, b)
    inertia = float(np.sum(mass[:, None] * u**2))
    return float(np.sqrt(energy / inertia)) if inertia > 0 and energy > 0 else 0.0


POWER_ITERATION_MAX_TRIANGLES = 20_000  # beyond: the element bound (about 10% conservative)


def critical_dt(omega: float, method: str = "symplectic_euler") -> float:
    """Largest stable Δt [s] of an explicit method for the undamped oscillator ω = ω_max."""
    factor = {"symplectic_euler": 2.0, "verlet": 2.0, "rk4": 2.0 * np.sqrt(2.0),
              "fire": 2.0}[method]  # (FIRE's steps are semi-implicit Euler ones)
    return float(factor / omega) if omega > 0 else float("inf")
