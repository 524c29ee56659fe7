"""The warp_fvm explicit step written with numpy alone: the peer "a user without Warp" would write.

The same scheme as warp_fvm (docs/scheme.md), vectorised over triangles and vertices:

    M_i = ρ A_i,  A_i = Σ_{e∋i} A_e / 3                median-dual mass [kg]
    F = D D0⁻¹,   D = [x_j − x_i | x_k − x_i]          per triangle
    E = ½(FᵀF − I),  P = F (λ tr(E) I + 2μE)            StVK, first Piola–Kirchhoff [Pa]
    f_c += P g_c,  g_c = −A_e ∇N_c                      nodal forces [N]; g_j, g_k are A_e times
                                                        minus the rows of D0⁻¹, g_i = −g_j − g_k
    v ← v + Δt (f/M + g),  x ← x + Δt v                 free vertices only (fixed: 1/M = 0, no g)

Tractions t [Pa] on a side add t·l/2 to each end vertex of each edge while start ≤ n Δt < stop.
A fair, not a naive, peer: the 2 × 2 algebra written out on [T] arrays and scattered by
``np.bincount`` (several times faster than batched ``@`` and ``np.add.at``), in the scene's
precision (the scatter sums in float64).
"""

import numpy as np

from warp_fvm.core.mesh import signed_areas
from warp_fvm.io.scene_build import fixed_mask


class NumpyFVM:
    """State (``x`` [m], ``v`` [m/s], shape [vertex_count, 2]) and the precomputed rest data."""

    def __init__(self, scene):
        s = self.dtype = np.dtype(scene.precision)
        mesh = scene.mesh
        X, T = mesh.vertices, mesh.triangles
        self.tri, self.n, fixed = T, mesh.vertex_count, fixed_mask(scene)
        area = signed_areas(X, T)
        dm = np.stack([X[T[:, 1]] - X[T[:, 0]], X[T[:, 2]] - X[T[:, 0]]], axis=-1)
        dm_inv = np.linalg.inv(dm)
        self.g = (-area[:, None, None] * dm_inv).astype(s)  # rows g_j, g_k [m], shape [T, 2, 2]
        self.m = [np.ascontiguousarray(dm_inv[:, a, b], dtype=s) for a in (0, 1) for b in (0, 1)]
        self.gc = [np.ascontiguousarray(self.g[:, a, b]) for a in (0, 1) for b in (0, 1)]
        self.corner_index = np.ascontiguousarray(T.T).ravel()  # all i, then all j, then all k
        mass = scene.material.density * np.bincount(T.ravel(), np.repeat(area / 3, 3), self.n)
        self.inv_mass = np.where(fixed, 0.0, 1.0 / mass).astype(s)[:, None]
        gravity = np.asarray(scene.gravity or (0.0, 0.0))
        self.gravity = np.where(fixed[:, None], 0.0, gravity[None, :]).astype(s)
        self.lam, self.mu = (s.type(p) for p in scene.material.lame())  # plane strain/stress
        self.tractions = []  # (start, stop, nodal force [V, 2] N)
        for tr in scene.tractions:
            e = mesh.sides[tr.side]
            half = 0.5 * np.linalg.norm(X[e[:, 1]] - X[e[:, 0]], axis=1)[:, None] * tr.value
            force = np.zeros((self.n, 2))
            np.add.at(force, e.T, half)  # both ends of each edge
            self.tractions.append((s.type(tr.start), s.type(tr.stop), force.astype(s)))
        o = np.asarray(scene.origin)
        self.x = np.where(fixed[:, None], X, o + np.asarray(scene.stretch) * (X - o)).astype(s)
        self.v = np.where(fixed[:, None], 0.0, np.asarray(scene.velocity)[None, :]).astype(s)
        self.dt, self.step_count = s.type(scene.time.dt), 0

    def forces(self, x):
        """Elastic nodal forces [N], shape [vertex_count, 2]."""
        p = x[self.tri]  # [T, 3, 2]
        (ax, ay), (bx, by) = (p[:, 1] - p[:, 0]).T, (p[:, 2] - p[:, 0]).T  # columns of D
        m00, m01, m10, m11 = self.m
        F00, F01 = ax * m00 + bx * m10, ax * m01 + bx * m11  # F = D D0⁻¹
        F10, F11 = ay * m00 + by * m10, ay * m01 + by * m11
        E00 = 0.5 * (F00 * F00 + F10 * F10 - 1)  # E = ½(FᵀF − I), symmetric
        E11 = 0.5 * (F01 * F01 + F11 * F11 - 1)
        E01 = 0.5 * (F00 * F01 + F10 * F11)
        tr = self.lam * (E00 + E11)
        two_mu = 2 * self.mu
        S00, S11, S01 = tr + two_mu * E00, tr + two_mu * E11, two_mu * E01  # S = λ tr(E) I + 2μE
        P00, P01 = F00 * S00 + F01 * S01, F00 * S01 + F01 * S11  # P = F S
        P10, P11 = F10 * S00 + F11 * S01, F10 * S01 + F11 * S11
        gjx, gjy, gkx, gky = self.gc
        fjx, fjy = P00 * gjx + P01 * gjy, P10 * gjx + P11 * gjy  # f_j = P g_j
        fkx, fky = P00 * gkx + P01 * gky, P10 * gkx + P11 * gky  # f_k = P g_k
        f = [np.bincount(self.corner_index, np.concatenate([-(fj + fk), fj, fk]), self.n)
             for fj, fk in ((fjx, fkx), (fjy, fky))]  # f_i = −(f_j + f_k), x then y
        return np.stack(f, axis=1).astype(self.dtype)

    def step(self, n=1):
        """Advance n symplectic Euler steps."""
        for _ in range(n):
            f = self.forces(self.x)
            t = self.dtype.type(self.step_count) * self.dt
            for start, stop, force in self.tractions:
                if start <= t < stop:
                    f += force
            self.v += self.dt * (self.inv_mass * f + self.gravity)
            self.x += self.dt * self.v
            self.step_count += 1


def run(scene, steps):
    """Positions [m] and velocities [m/s] (float64, [vertex_count, 2]) after ``steps`` steps."""
    sim = NumpyFVM(scene)
    sim.step(steps)
    return sim.x.astype(np.float64), sim.v.astype(np.float64)
