"""Warp kernels of the explicit FVM step and of the per-frame diagnostics.

One step of symplectic (semi-implicit) Euler (seed §3.4), for each free vertex i:

    f_i  = Σ_e P^e g_i^e  (+ traction loads)        elastic force of the clever rewrite
    v_i ← v_i + Δt (f_i / M_i + g)                  g: gravitational acceleration
    x_i ← x_i + Δt v_i

with M_i = ρ A_i. Fixed (Dirichlet) vertices have 1/M_i = 0 and no gravity, so they never move.
Traction loads (force per edge t·l, half to each end vertex, precomputed) act while
start ≤ t < stop, with t = clock·Δt read on the device so that a captured graph replays correctly.

``make_kernels(scalar, model, deterministic, batched)`` builds the structs and kernels for one
precision and material. ``batched=True`` (``warp-fvm sweep``, ``batch.py``) compiles the variant
for stacked meshes: λ, μ are read per triangle (``Elements.lam_e``, ``mu_e``) and the external
work, the diagnostic sums and min det F accumulate per variant (``Elements.variant``,
``Nodes.variant``: the variant of each triangle and vertex). Without it those arrays stay empty
and the slot helpers below fold to the constants of the single-scene kernels. On CUDA, atomic accumulation order varies from run to run, so float sums differ in
the last bits; ``deterministic=True`` compiles the kernels in Warp's RUN_TO_RUN deterministic mode
(bit-exact repeats on the same GPU architecture). The CPU is deterministic either way.
"""


import functools
from types import SimpleNamespace

import warp as wp

from .material import material_funcs


@functools.cache
def make_kernels(scalar, model: str = "stvk", deterministic: bool = False,
                 batched: bool = False) -> SimpleNamespace:
    options = {"deterministic": wp.DeterministicMode.RUN_TO_RUN} if deterministic else {}
    vec2 = wp.types.vector(2, scalar)
    mat22 = wp.types.matrix((2, 2), scalar)
    law = material_funcs(scalar, model)

    @wp.struct
    class Elements:
        """Per-triangle rest data and material. Arrays have shape [triangle_count]."""

        tri: wp.array(dtype=wp.vec3i)  # vertex indices (i, j, k), counter-clockwise
        dm_inv: wp.array(dtype=mat22)  # D0⁻¹ [1/m]
        corner: wp.array(dtype=mat22)  # rows g_j, g_k [m]; g_i = −g_j − g_k
        area: wp.array(dtype=scalar)  # A_e [m²]
        lam: scalar  # Lamé λ [Pa]
        mu: scalar  # Lamé μ [Pa]
        lam_e: wp.array(dtype=scalar)  # batched only: λ per triangle [Pa]
        mu_e: wp.array(dtype=scalar)  # batched only: μ per triangle [Pa]
        variant: wp.array(dtype=wp.int32)  # batched only: variant of each triangle

    @wp.struct
    class Nodes:
        """Per-vertex rest data. Arrays have shape [vertex_count]."""

        mass: wp.array(dtype=scalar)  # M_i = ρ A_i [kg]
        inv_mass: wp.array(dtype=scalar)  # 1/M_i [1/kg], 0 for fixed vertices
        gravity: vec2  # gravitational acceleration [m/s²] (zero when the scene has none)
        damping: scalar  # mass-proportional damping c [1/s]: force −c M v (0: none)
        variant: wp.array(dtype=wp.int32)  # batched only: variant of each vertex

    @wp.struct
    class Loads:
        """Traction loads and the device clock. Entry arrays have shape [entry_count]."""

        vertex: wp.array(dtype=wp.int32)  # vertex receiving the entry's force
        group: wp.array(dtype=wp.int32)  # index of the [[traction]] table
        force: wp.array(dtype=vec2)  # nodal force [N]
        window: wp.array(dtype=vec2)  # per group: [start, stop) [s]
        f_ext: wp.array(dtype=vec2)  # traction force this step [N], shape [vertex_count]
        f_ext_prev: wp.array(dtype=vec2)  # traction force of the previous step (verlet) [N]
        work: wp.array(dtype=wp.float64)  # external work done so far [J], shape [variants]
        clock: wp.array(dtype=wp.int32)  # steps taken, shape [1]
        active: wp.int32  # 1 if the scene has tractions

    if batched:
        @wp.func
        def lame_lam(e: Elements, tid: int):
            return e.lam_e[tid]

        @wp.func
        def lame_mu(e: Elements, tid: int):
            return e.mu_e[tid]

        @wp.func
        def element_slot(e: Elements, tid: int):
            return e.variant[tid]

        @wp.func
        def node_slot(nodes: Nodes, i: int):
            return nodes.variant[i]
    else:
        @wp.func
        def lame_lam(e: Elements, tid: int):
            return e.lam

        @wp.func
        def lame_mu(e: Elements, tid: int):
            return e.mu

        @wp.func
        def element_slot(e: Elements, tid: int):
            return int(0)

        @wp.func
        def node_slot(nodes: Nodes, i: int):
            return int(0)

    @wp.func
    def deformation_gradient(e: Elements, t: wp.vec3i, x: wp.array(dtype=vec2), tid: int):
        """F = D D0⁻¹ with D = [x_j − x_i | x_k − x_i]."""
        xi = x[t[0]]
        D = wp.matrix_from_cols(x[t[1]] - xi, x[t[2]] - xi)
        return D @ e.dm_inv[tid]

    @wp.kernel(module="unique", module_options=options)
    def elastic_forces(e: Elements, x: wp.array(dtype=vec2), f: wp.array(dtype=vec2)):
        """f_j += P g_j, f_k += P g_k, f_i += −(P g_j + P g_k), accumulated atomically."""
        tid = wp.tid()
        t = e.tri[tid]
        P = law.pk1(deformation_gradient(e, t, x, tid), lame_lam(e, tid), lame_mu(e, tid))
        g = e.corner[tid]
        fj = P @ g[0]
        fk = P @ g[1]
        wp.atomic_add(f, t[0], -(fj + fk))
        wp.atomic_add(f, t[1], fj)
        wp.atomic_add(f, t[2], fk)

    @wp.kernel(module="unique", module_options=options)
    def apply_tractions(loads: Loads, dt: scalar, offset: scalar):
        """f_ext[v] += force of each entry whose group is active at t = (clock + offset) Δt."""
        k = wp.tid()
        t = (scalar(loads.clock[0]) + offset) * dt
        w = loads.window[loads.group[k]]
        if t >= w[0] and t < w[1]:
            wp.atomic_add(loads.f_ext, loads.vertex[k], loads.force[k])

    @wp.func
    def euler_velocity(nodes: Nodes, loads: Loads, dt: scalar, i: int, force: vec2, v: vec2):
        """v_new = (v + Δt ((f + f_ext)/M + g)) / (1 + c Δt) (g and 1/M zero on fixed vertices);
        reads and clears f_ext, adds Δt f_ext · v_new to the external work, advances the clock
        (thread 0)."""
        w = nodes.inv_mass[i]
        fe = vec2()
        if loads.active != 0:
            fe = loads.f_ext[i]
            loads.f_ext[i] = vec2()
        gravity = vec2()
        if w > scalar(0.0):
            gravity = nodes.gravity
        v_new = (v + dt * (w * (force + fe) + gravity)) / (scalar(1.0) + dt * nodes.damping)
        if loads.active != 0:
            if fe[0] != scalar(0.0) or fe[1] != scalar(0.0):
                wp.atomic_add(loads.work, node_slot(nodes, i), wp.float64(dt * wp.dot(fe, v_new)))
        if i == 0:
            loads.clock[0] = loads.clock[0] + 1
        return v_new

    @wp.kernel(module="unique", module_options=options)
    def symplectic_euler(nodes: Nodes, loads: Loads, dt: scalar, x: wp.array(dtype=vec2),
                         v: wp.array(dtype=vec2), f: wp.array(dtype=vec2),
                         x_out: wp.array(dtype=vec2), v_out: wp.array(dtype=vec2)):
        """v ← (v + Δt (f/M + g)) / (1 + c Δt), x ← x + Δt v; then f ← 0 for the next step.

        The damping −c M v is taken implicitly (stable for any c); with c = 0 the division is
        by exactly 1 and changes nothing.

        External work W += Δt f_ext · v_new, exact for a force constant over the step.
        """
        i = wp.tid()
        v_new = euler_velocity(nodes, loads, dt, i, f[i], v[i])
        x_out[i] = x[i] + dt * v_new
        v_out[i] = v_new
        f[i] = vec2()

    @wp.kernel(module="unique", module_options=options)
    def element_diagnostics(e: Elements, x: wp.array(dtype=vec2),
                            energy_density: wp.array(dtype=scalar), det: wp.array(dtype=scalar),
                            sums: wp.array(dtype=wp.float64), min_det: wp.array(dtype=scalar)):
        """Ψ(F^e), det F^e per triangle; sums[1] += Ψ A_e; min_det = min det F (batched: per
        variant s, sums[3 s + 1] and min_det[s])."""
        tid = wp.tid()
        F = deformation_gradient(e, e.tri[tid], x, tid)
        psi = law.energy(F, lame_lam(e, tid), lame_mu(e, tid))
        J = wp.determinant(F)
        energy_density[tid] = psi
        det[tid] = J
        slot = element_slot(e, tid)
        wp.atomic_add(sums, 3 * slot + 1, wp.float64(psi * e.area[tid]))
        wp.atomic_min(min_det, slot, J)

    @wp.kernel(module="unique", module_options=options)
    def node_diagnostics(nodes: Nodes, x: wp.array(dtype=vec2), v: wp.array(dtype=vec2),
                         x0: wp.array(dtype=vec2), sums: wp.array(dtype=wp.float64)):
        """sums[0] += ½ M |v|² (kinetic), sums[2] += −M g · (x − x0) (gravity potential);
        batched: sums[3 s], sums[3 s + 2] of the vertex's variant s."""
        i = wp.tid()
        m = nodes.mass[i]
        vi = v[i]
        base = 3 * node_slot(nodes, i)
        wp.atomic_add(sums, base, wp.float64(scalar(0.5) * m * wp.dot(vi, vi)))
        if nodes.inv_mass[i] > scalar(0.0):
            wp.atomic_add(sums, base + 2, wp.float64(-m * wp.dot(nodes.gravity, x[i] - x0[i])))

    return SimpleNamespace(
        scalar=scalar, vec2=vec2, mat22=mat22, Elements=Elements, Nodes=Nodes, Loads=Loads,
        elastic_forces=elastic_forces, apply_tractions=apply_tractions,
        symplectic_euler=symplectic_euler, element_diagnostics=element_diagnostics,
        euler_velocity=euler_velocity, deformation_gradient=deformation_gradient, law=law,
        node_diagnostics=node_diagnostics, batched=batched, lame_lam=lame_lam, lame_mu=lame_mu,
    )
