"""Per-frame reductions on the device: energies and min det F, per variant.

For a state (x, v) with x0 the positions at t = 0 (all sums float64):

    kinetic   K = ½ Σ_i M_i |v_i|²
    elastic   U = Σ_e Ψ(F^e) A_e
    gravity   G = −Σ_i M_i g · (x_i − x0_i)     (free vertices; potential relative to the start)
    min det F = min_e det F^e

plus Ψ and det F per triangle (kept for the writers). In a model of several variants each sum
and the minimum are accumulated in the slot of the triangle's or vertex's variant. The edge
scheme's kernel is ``edge_kernels.edge_diagnostics`` (U = Σ_k A_k Ψ(F_k)).
"""


import functools
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import warp as wp

from .kernels import make_kernels, module_options


SERIES_COLUMNS = ("step", "time", "kinetic", "elastic", "gravity", "external_work", "total",
                  "min_det_f", "probe_ux", "probe_uy")


@dataclass(frozen=True)
class Frame:
    """Diagnostics of one output frame (energies [J], displacements [m]).

    external_work: work of the tractions (and control forces) so far; total = kinetic +
    elastic + gravity − external_work, which the exact dynamics conserves; probe_ux/uy: the
    displacement x − X of the (first) probe point; probes: (ux, uy) of each further probe,
    flattened (the series columns ``probe_<name>_ux``, ``probe_<name>_uy``).
    """

    step: int
    time: float
    kinetic: float
    elastic: float
    gravity: float
    external_work: float
    total: float
    min_det_f: float
    probe_ux: float
    probe_uy: float
    probes: tuple[float, ...] = ()

    def row(self) -> tuple:
        """The values of ``SERIES_COLUMNS`` and then of the further probes."""
        return tuple(getattr(self, c) for c in SERIES_COLUMNS) + tuple(self.probes)


@functools.cache
def make_diagnostic_kernels(precision, material, batched: bool = False,
                            deterministic: bool = False) -> SimpleNamespace:
    options = module_options(deterministic)
    k = make_kernels(precision, material, batched, deterministic)
    S, C, vec2 = k.S, k.C, k.vec2

    @wp.kernel(module="unique", module_options=options)
    def element_diagnostics(e: k.Elements, x: wp.array(dtype=vec2),
                            energy_density: wp.array(dtype=C), det: wp.array(dtype=C),
                            sums: wp.array(dtype=wp.float64), min_det: wp.array(dtype=C)):
        """Ψ(F^e), det F^e per triangle; sums[3 s + 1] += Ψ A_e; min_det[s] = min det F."""
        tid = wp.tid()
        F = k.deformation_gradient(e, e.tri[tid], x, tid)
        psi = k.law.energy(F, k.lame_lam(e, tid), k.lame_mu(e, tid))
        J = wp.determinant(F)
        energy_density[tid] = psi
        det[tid] = J
        slot = k.element_slot(e, tid)
        wp.atomic_add(sums, 3 * slot + 1, wp.float64(psi * e.area[tid]))
        wp.atomic_min(min_det, slot, J)

    @wp.kernel(module="unique", module_options=options)
    def node_diagnostics(nodes: k.Nodes, x: wp.array(dtype=vec2), v: wp.array(dtype=vec2),
                         x0: wp.array(dtype=vec2), sums: wp.array(dtype=wp.float64)):
        """sums[3 s] += ½ M |v|² (kinetic), sums[3 s + 2] += −M g · (x − x0) (gravity)."""
        i = wp.tid()
        m = nodes.mass[i]
        vi = v[i]
        base = 3 * k.node_slot(nodes, i)
        wp.atomic_add(sums, base, wp.float64(S(0.5) * m * wp.dot(vi, vi)))
        if nodes.inv_mass[i] > S(0.0):
            wp.atomic_add(sums, base + 2, wp.float64(-m * wp.dot(nodes.gravity, x[i] - x0[i])))

    @wp.kernel(module="unique", module_options=options)
    def pack_frame(sums: wp.array(dtype=wp.float64), min_det: wp.array(dtype=C),
                   work: wp.array(dtype=wp.float64), control_work: wp.array(dtype=wp.float64),
                   x: wp.array(dtype=vec2), probe: wp.array(dtype=wp.int32),
                   out: wp.array(dtype=wp.float64)):
        """One thread: out = [sums (3V), min det F (V), work + control work (V), x of the
        probe vertices (2P)], so that a frame needs one small copy to the host."""
        nv = min_det.shape[0]
        for q in range(3 * nv):
            out[q] = sums[q]
        for s in range(nv):
            out[3 * nv + s] = wp.float64(min_det[s])
            w = work[s]
            if control_work.shape[0] == nv:
                w = w + control_work[s]
            out[4 * nv + s] = w
        for p in range(probe.shape[0]):
            xp = x[probe[p]]
            out[5 * nv + 2 * p] = wp.float64(xp[0])
            out[5 * nv + 2 * p + 1] = wp.float64(xp[1])

    return SimpleNamespace(element_diagnostics=element_diagnostics,
                           node_diagnostics=node_diagnostics, pack_frame=pack_frame)


class Reductions:
    """Device buffers and launches of the per-frame reductions of one model; ``probe_vertices``
    (global indices) are read back with the sums, in one copy per frame."""

    def __init__(self, model, probe_vertices=()):
        self.model = model
        self.kernels = make_diagnostic_kernels(model.precision, model.law, model.k.batched,
                                               model.deterministic)
        dev, C, s = model.device, model.k.C, model.variant_count
        self.sums = wp.zeros(3 * s, dtype=wp.float64, device=dev)
        self.min_det = wp.zeros(s, dtype=C, device=dev)
        self.energy_density = wp.zeros(model.triangle_count, dtype=C, device=dev)
        self.det_f = wp.zeros(model.triangle_count, dtype=C, device=dev)
        self.probe = wp.array(np.asarray(probe_vertices, dtype=np.int32).reshape(-1),
                              dtype=wp.int32, device=dev)
        self.packed = wp.zeros(5 * s + 2 * len(self.probe), dtype=wp.float64, device=dev)
        self._no_control = wp.zeros(0, dtype=wp.float64, device=dev)

    def run(self, state, x0, control=None) -> SimpleNamespace:
        """Reduce ``state``; returns per variant ``kinetic``, ``elastic``, ``gravity``,
        ``work`` (tractions and ``control``) [J], ``min_det_f`` (numpy [variant_count],
        float64) and ``probe_x`` [probe vertices, 2] m."""
        m, dev = self.model, self.model.device
        self.sums.zero_()
        self.min_det.fill_(np.inf)
        if m.edges is None:
            wp.launch(self.kernels.element_diagnostics, m.triangle_count,
                      inputs=[m.elements, state.x, self.energy_density, self.det_f, self.sums,
                              self.min_det], device=dev)
        else:  # edge scheme: energy of the smoothed F_k, min det over F_t and F_k
            wp.launch(m.ek.edge_diagnostics, m.triangle_count,
                      inputs=[m.elements, m.edges, state.x, self.energy_density, self.det_f,
                              self.sums, self.min_det], device=dev)
        wp.launch(self.kernels.node_diagnostics, m.vertex_count,
                  inputs=[m.nodes, state.x, state.v, x0, self.sums], device=dev)
        cw = control.work if control is not None else self._no_control
        wp.launch(self.kernels.pack_frame, 1, inputs=[self.sums, self.min_det, state.work, cw,
                                                      state.x, self.probe, self.packed],
                  device=dev)
        out = self.packed.numpy()
        s = m.variant_count
        sums = out[:3 * s].reshape(-1, 3)
        return SimpleNamespace(kinetic=sums[:, 0], elastic=sums[:, 1], gravity=sums[:, 2],
                               min_det_f=out[3 * s:4 * s], work=out[4 * s:5 * s],
                               probe_x=out[5 * s:].reshape(-1, 2))
