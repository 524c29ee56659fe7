"""Kernels of the velocity-Verlet and classical RK4 integrators (orchestrated in integrator.py).

With the nodal acceleration a_i(x, v, t) = (f_i(x) + f_ext,i(t)) / M_i + g − c v on free
vertices (0 on fixed ones):

velocity Verlet (kick–drift–kick leapfrog; second order, symplectic for c = 0, one force
evaluation per step, a(x_n) kept from the previous step):

    v_½ = v_n + ½ Δt a_n,   x_{n+1} = x_n + Δt v_½,   v_{n+1} = v_½ + ½ Δt a(x_{n+1}, v_½)

classical RK4 on y = (x, v), y' = (v, a): stages at t, t + ½Δt, t + ½Δt, t + Δt,

    y_{n+1} = y_n + Δt/6 (k1 + 2 k2 + 2 k3 + k4)   (fourth order, not symplectic).

External work: Verlet uses the trapezoid rule W += ½ Δt (f_ext,n + f_ext,n+1) · v_½ (exact
for forces linear in time); RK4 integrates the power f_ext · v with its own weights.
"""

import functools
from types import SimpleNamespace

import warp as wp

from .kernels import make_kernels


@functools.cache
def make_time_kernels(scalar, model: str = "stvk", deterministic: bool = False):
    options = {"deterministic": wp.DeterministicMode.RUN_TO_RUN} if deterministic else {}
    k = make_kernels(scalar, model, deterministic)
    vec2, Nodes, Loads = k.vec2, k.Nodes, k.Loads
    half = scalar(0.5)

    @wp.func
    def acceleration(nodes: Nodes, i: int, force: vec2, v: vec2):
        """a = f/M + g − c v on free vertices, 0 on fixed ones."""
        w = nodes.inv_mass[i]
        if w > scalar(0.0):
            return w * force + nodes.gravity - nodes.damping * v
        return vec2()

    @wp.func
    def take_traction(loads: Loads, i: int):
        """Read and clear this step's traction force of vertex i."""
        fe = vec2()
        if loads.active != 0:
            fe = loads.f_ext[i]
            loads.f_ext[i] = vec2()
        return fe

    @wp.kernel(module="unique", module_options=options)
    def verlet_prime(nodes: Nodes, loads: Loads, v: wp.array(dtype=vec2),
                     f: wp.array(dtype=vec2), acc: wp.array(dtype=vec2)):
        """acc = a(x_n, v_n); keep this step's traction in f_ext_prev; clear f."""
        i = wp.tid()
        fe = take_traction(loads, i)
        acc[i] = acceleration(nodes, i, f[i] + fe, v[i])
        if loads.active != 0:
            loads.f_ext_prev[i] = fe
        f[i] = vec2()

    @wp.kernel(module="unique", module_options=options)
    def verlet_drift(loads: Loads, dt: scalar, x: wp.array(dtype=vec2),
                     v: wp.array(dtype=vec2), acc: wp.array(dtype=vec2)):
        """v ← v + ½ Δt a_n (now v_½), x ← x + Δt v_½; W += ½ Δt f_ext,n · v_½."""
        i = wp.tid()
        vh = v[i] + half * dt * acc[i]
        v[i] = vh
        x[i] = x[i] + dt * vh
        if loads.active != 0:
            fp = loads.f_ext_prev[i]
            if fp[0] != scalar(0.0) or fp[1] != scalar(0.0):
                wp.atomic_add(loads.work, 0, wp.float64(half * dt * wp.dot(fp, vh)))

    @wp.kernel(module="unique", module_options=options)
    def verlet_kick(nodes: Nodes, loads: Loads, dt: scalar, v: wp.array(dtype=vec2),
                    f: wp.array(dtype=vec2), acc: wp.array(dtype=vec2)):
        """a_{n+1} = a(x_{n+1}, v_½), v ← v_½ + ½ Δt a_{n+1}; W += ½ Δt f_ext,n+1 · v_½."""
        i = wp.tid()
        fe = take_traction(loads, i)
        vh = v[i]
        a = acceleration(nodes, i, f[i] + fe, vh)
        acc[i] = a
        v[i] = vh + half * dt * a
        f[i] = vec2()
        if loads.active != 0:
            loads.f_ext_prev[i] = fe
            if fe[0] != scalar(0.0) or fe[1] != scalar(0.0):
                wp.atomic_add(loads.work, 0, wp.float64(half * dt * wp.dot(fe, vh)))
        if i == 0:
            loads.clock[0] = loads.clock[0] + 1

    @wp.kernel(module="unique", module_options=options)
    def rk4_stage(nodes: Nodes, loads: Loads, dt: scalar, weight: scalar, next_coef: scalar,
                  last: int, x: wp.array(dtype=vec2), v: wp.array(dtype=vec2),
                  xs: wp.array(dtype=vec2), vs: wp.array(dtype=vec2), f: wp.array(dtype=vec2),
                  xa: wp.array(dtype=vec2), va: wp.array(dtype=vec2)):
        """k = (v_s, a(x_s, v_s, t_s)); accumulate weight · k; set the next stage point
        y_s' = y_n + next_coef Δt k, or, at the last stage, y_{n+1} = y_n + Δt/6 Σ weight k."""
        i = wp.tid()
        fe = take_traction(loads, i)
        kx = vs[i]
        kv = acceleration(nodes, i, f[i] + fe, kx)
        f[i] = vec2()
        sx = xa[i] + weight * kx
        sv = va[i] + weight * kv
        if loads.active != 0:
            if fe[0] != scalar(0.0) or fe[1] != scalar(0.0):
                wp.atomic_add(loads.work, 0,
                              wp.float64(weight * dt / scalar(6.0) * wp.dot(fe, kx)))
        if last != 0:
            xn = x[i] + dt / scalar(6.0) * sx
            vn = v[i] + dt / scalar(6.0) * sv
            x[i] = xn
            v[i] = vn
            xs[i] = xn
            vs[i] = vn
            xa[i] = vec2()
            va[i] = vec2()
            if i == 0:
                loads.clock[0] = loads.clock[0] + 1
        else:
            xa[i] = sx
            va[i] = sv
            xs[i] = x[i] + next_coef * dt * kx
            vs[i] = v[i] + next_coef * dt * kv

    return SimpleNamespace(verlet_prime=verlet_prime, verlet_drift=verlet_drift,
                           verlet_kick=verlet_kick, rk4_stage=rk4_stage)
