"""Gather assembly: one fused kernel per symplectic-Euler step, no atomics, deterministic.

Instead of each triangle scattering P g to its three vertices with atomics, each vertex i walks
its incident triangle corners through a CSR list built once (``corner_offsets`` [n + 1],
``corners`` [3m], entry = 3 e + c for corner c of triangle e), recomputes F^e and P^e there, and
sums f_i = Σ P^e g_c^e in a fixed order; then it integrates at once. Each triangle's stress is
recomputed at its three corners: more arithmetic, one launch instead of two, no force array, and
the same sum in the same order on every run and device. Positions are read from ``state_in`` by
the neighbours while ``state_out`` is written, so the states must differ.
"""


import functools
from types import SimpleNamespace

import numpy as np
import warp as wp

from .base import Solver, check_dt
from .explicit_kernels import make_explicit_kernels


def corner_adjacency(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(offsets [n + 1], corners [3m]) with the corners of vertex i in
    corners[offsets[i]:offsets[i + 1]], ascending."""
    flat = triangles.ravel()
    order = np.argsort(flat, kind="stable").astype(np.int32)
    counts = np.bincount(flat, minlength=int(flat.max()) + 1)
    return np.concatenate([[0], np.cumsum(counts)]).astype(np.int32), order


@functools.cache
def make_gather_kernels(precision, material, deterministic: bool = False):
    ek = make_explicit_kernels(precision, material, False, deterministic)
    from ..core.kernels import make_kernels, module_options

    k = make_kernels(precision, material, False, deterministic)
    S = k.S

    @wp.struct
    class Adjacency:
        offsets: wp.array(dtype=wp.int32)  # [vertex_count + 1]
        corners: wp.array(dtype=wp.int32)  # [3 triangle_count]: 3 e + local corner

    @wp.kernel(module="unique", module_options=module_options())
    def gather_symplectic_euler(e: k.Elements, nodes: k.Nodes, loads: k.Loads,
                                control: k.ControlArrays, adj: Adjacency, dt: S,
                                s_in: k.StateArrays, s_out: k.StateArrays):
        """f_i = Σ_{corners c of i} P^e g_c^e, then the symplectic Euler update of vertex i."""
        i = wp.tid()
        force = k.vec2c()
        for q in range(adj.offsets[i], adj.offsets[i + 1]):
            code = adj.corners[q]
            tid = code // 3
            c = code - 3 * tid
            P = k.law.pk1(k.deformation_gradient(e, e.tri[tid], s_in.x, tid), e.lam, e.mu)
            G = e.corner[tid]
            g = -(G[0] + G[1])
            if c == 1:
                g = G[0]
            elif c == 2:
                g = G[1]
            force = force + P @ g
        ek.euler_point(nodes, loads, control, dt, i, k.vec2a(force), s_in, s_out)
        ek.begin(s_in, s_out, i)

    return SimpleNamespace(Adjacency=Adjacency, gather_symplectic_euler=gather_symplectic_euler)


class GatherSymplecticEuler(Solver):
    """Symplectic Euler with gather assembly (see the module docstring); single-variant models."""

    name, order, in_place = "symplectic_euler", 1, False

    def __init__(self, model):
        super().__init__(model)
        if model.variant_count > 1:
            raise ValueError("gather assembly runs single-variant models only")
        if model.scheme != "triangle":
            raise ValueError("gather assembly runs the triangle scheme only")
        self.gk = make_gather_kernels(model.precision, model.law, model.deterministic)
        offsets, corners = corner_adjacency(model.triangles)
        self.adj = self.gk.Adjacency()
        self.adj.offsets = wp.array(offsets, dtype=wp.int32, device=model.device)
        self.adj.corners = wp.array(corners, dtype=wp.int32, device=model.device)

    def step(self, state_in, state_out, dt: float, control=None) -> None:
        check_dt(dt)
        if state_out is state_in:
            raise ValueError("gather assembly needs two states (state_out is not state_in)")
        m, k = self.model, self.model.k
        wp.launch(self.gk.gather_symplectic_euler, m.vertex_count,
                  inputs=[m.elements, m.nodes, m.loads, self._control(control), self.adj,
                          k.S(dt), state_in.arrays(k), state_out.arrays(k)], device=m.device)
        self._advance_tractions(1.0, dt, state_in.f_ext, state_out.v, state_out)
