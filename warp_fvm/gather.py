"""Gather assembly: one fused kernel per symplectic-Euler step, no atomics, deterministic.

Instead of each triangle scattering P g to its three vertices with atomics, each vertex i walks
its incident triangle corners through a CSR list built once (``corner_offsets`` [n + 1],
``corners`` [3m], entry = 3 e + c for corner c of triangle e), recomputes F^e and P^e there, and
sums f_i = Σ P^e g_c^e in a fixed order; then it integrates at once. Each triangle's stress is
recomputed at its three corners: more arithmetic, one launch instead of two, no force array, and
the same sum in the same order on every run and device. Positions are double-buffered (x_in is
read by neighbours while x_out is written).
"""

import functools
from types import SimpleNamespace

import numpy as np
import warp as wp

from .kernels import make_kernels


def corner_adjacency(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(offsets [n + 1], corners [3m]) with the corners of vertex i in
    corners[offsets[i]:offsets[i + 1]], ascending."""
    flat = triangles.ravel()
    order = np.argsort(flat, kind="stable").astype(np.int32)
    counts = np.bincount(flat, minlength=int(flat.max()) + 1)
    return np.concatenate([[0], np.cumsum(counts)]).astype(np.int32), order


@functools.cache
def make_gather_kernels(scalar, model: str = "stvk", deterministic: bool = False):
    k = make_kernels(scalar, model, deterministic)
    vec2, Elements, Nodes, Loads = k.vec2, k.Elements, k.Nodes, k.Loads

    @wp.struct
    class Adjacency:
        offsets: wp.array(dtype=wp.int32)  # [vertex_count + 1]
        corners: wp.array(dtype=wp.int32)  # [3 triangle_count]: 3 e + local corner

    @wp.kernel(module="unique")
    def gather_symplectic_euler(e: Elements, nodes: Nodes, loads: Loads, adj: Adjacency,
                                dt: scalar, x: wp.array(dtype=vec2), v: wp.array(dtype=vec2),
                                x_out: wp.array(dtype=vec2)):
        """f_i = Σ_{corners c of i} P^e g_c^e, then the symplectic Euler update of vertex i."""
        i = wp.tid()
        force = vec2()
        for q in range(adj.offsets[i], adj.offsets[i + 1]):
            code = adj.corners[q]
            tid = code // 3
            c = code - 3 * tid
            P = k.law.pk1(k.deformation_gradient(e, e.tri[tid], x, tid), e.lam, e.mu)
            G = e.corner[tid]
            g = -(G[0] + G[1])
            if c == 1:
                g = G[0]
            elif c == 2:
                g = G[1]
            force = force + P @ g
        v_new = k.euler_velocity(nodes, loads, dt, i, force, v[i])
        v[i] = v_new
        x_out[i] = x[i] + dt * v_new

    return SimpleNamespace(Adjacency=Adjacency, gather_symplectic_euler=gather_symplectic_euler)


class GatherSymplecticEuler:
    """Symplectic Euler with gather assembly (see the module docstring). ``parity`` says which
    of the two position buffers holds the current positions."""

    name, explicit, order = "symplectic_euler", True, 1

    def prime(self, model, state) -> None:
        self.gk = make_gather_kernels(model.wp_scalar, model.scene.material.model)
        offsets, corners = corner_adjacency(model.scene.mesh.triangles)
        self.adj = self.gk.Adjacency()
        self.adj.offsets = wp.array(offsets, dtype=wp.int32, device=model.device)
        self.adj.corners = wp.array(corners, dtype=wp.int32, device=model.device)
        self.buffers = [state.x, wp.zeros_like(state.x)]
        self.parity = 0
        self.state = state

    def set_parity(self, parity: int) -> None:
        self.parity = parity
        self.state.x = self.buffers[parity]

    def step(self, model, state_in, state_out, dt: float) -> None:
        assert state_out is state_in is self.state, "gather assembly updates its own state"
        if model.traction_count:
            wp.launch(model.k.apply_tractions, model.traction_count,
                      inputs=[model.loads, model.wp_scalar(dt), model.wp_scalar(0.0)],
                      device=model.device)
        wp.launch(self.gk.gather_symplectic_euler, model.vertex_count,
                  inputs=[model.elements, model.nodes, model.loads, self.adj,
                          model.wp_scalar(dt), self.buffers[self.parity], state_in.v,
                          self.buffers[1 - self.parity]], device=model.device)
        self.set_parity(1 - self.parity)
