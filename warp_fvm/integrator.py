"""Time integrators: orchestration of kernel launches only (kernels live in ``kernels.py``,
``time_kernels.py`` and ``implicit.py``).

Each integrator has ``prime(model, state)`` (called once, and again after a checkpoint is
restored, to rebuild what it keeps between steps from the state) and
``step(model, state_in, state_out, dt)``. Explicit integrators are graph-safe: a step is a
fixed sequence of launches whose time comes from the device clock.
"""

import warp as wp

from .implicit import ImplicitIntegrator
from .model import Model, State
from .time_kernels import make_time_kernels


def _forces(model: Model, x, f, dt: float, offset: float) -> None:
    """Tractions active at t = (clock + offset) Δt into loads.f_ext; elastic forces of x into f."""
    s, dev = model.wp_scalar, model.device
    if model.traction_count:
        wp.launch(model.k.apply_tractions, model.traction_count,
                  inputs=[model.loads, s(dt), s(offset)], device=dev)
    wp.launch(model.k.elastic_forces, model.triangle_count, inputs=[model.elements, x, f],
              device=dev)


class SymplecticEuler:
    """Semi-implicit Euler (seed §3.4): v ← v + Δt a(x), then x ← x + Δt v. First order,
    symplectic, stable for Δt ≤ 2/ω_max. One force evaluation per step."""

    name, explicit, order = "symplectic_euler", True, 1

    def prime(self, model: Model, state: State) -> None:
        pass

    def step(self, model: Model, state_in: State, state_out: State, dt: float) -> None:
        """Advance one step. ``state_out`` may be ``state_in`` (in-place update).

        Forces accumulate in ``state_in.f``, which the integrate kernel leaves zeroed.
        """
        _forces(model, state_in.x, state_in.f, dt, 0.0)
        wp.launch(model.k.symplectic_euler, model.vertex_count,
                  inputs=[model.nodes, model.loads, model.wp_scalar(dt), state_in.x, state_in.v,
                          state_in.f, state_out.x, state_out.v], device=model.device)


class Verlet:
    """Velocity Verlet (leapfrog): second order, symplectic, stable for Δt ≤ 2/ω_max, one force
    evaluation per step (the acceleration is kept between steps). In place only."""

    name, explicit, order = "verlet", True, 2

    def prime(self, model: Model, state: State) -> None:
        self.tk = make_time_kernels(model.wp_scalar, model.scene.material.model)
        self.acc = wp.zeros_like(state.v)
        _forces(model, state.x, state.f, model.scene.time.dt, 0.0)  # a(x_n) at t_n
        wp.launch(self.tk.verlet_prime, model.vertex_count,
                  inputs=[model.nodes, model.loads, state.v, state.f, self.acc],
                  device=model.device)

    def step(self, model: Model, state_in: State, state_out: State, dt: float) -> None:
        assert state_out is state_in, "verlet updates the state in place"
        s, dev, n = model.wp_scalar, model.device, model.vertex_count
        wp.launch(self.tk.verlet_drift, n, inputs=[model.loads, s(dt), state_in.x, state_in.v,
                  self.acc], device=dev)
        _forces(model, state_in.x, state_in.f, dt, 1.0)
        wp.launch(self.tk.verlet_kick, n, inputs=[model.nodes, model.loads, s(dt), state_in.v,
                  state_in.f, self.acc], device=dev)


class RK4:
    """Classical fourth-order Runge–Kutta on (x, v): four force evaluations per step, not
    symplectic (its energy drifts), stable for Δt ≤ 2√2/ω_max. In place only."""

    name, explicit, order = "rk4", True, 4
    STAGES = ((1.0, 0.5, 0.0), (2.0, 0.5, 0.5), (2.0, 1.0, 0.5), (1.0, 0.0, 1.0))  # w, next, t

    def prime(self, model: Model, state: State) -> None:
        self.tk = make_time_kernels(model.wp_scalar, model.scene.material.model)
        self.xs, self.vs = wp.clone(state.x), wp.clone(state.v)
        self.xa, self.va = wp.zeros_like(state.x), wp.zeros_like(state.v)

    def step(self, model: Model, state_in: State, state_out: State, dt: float) -> None:
        assert state_out is state_in, "rk4 updates the state in place"
        s, dev = model.wp_scalar, model.device
        for stage, (weight, next_coef, offset) in enumerate(self.STAGES):
            _forces(model, self.xs, state_in.f, dt, offset)
            wp.launch(self.tk.rk4_stage, model.vertex_count,
                      inputs=[model.nodes, model.loads, s(dt), s(weight), s(next_coef),
                              int(stage == 3), state_in.x, state_in.v, self.xs, self.vs,
                              state_in.f, self.xa, self.va], device=dev)


class ImplicitEuler(ImplicitIntegrator):
    """Backward Euler: first order, unconditionally stable, dissipates energy."""

    name, order = "implicit_euler", 1

    def __init__(self, **options):
        super().__init__(1.0, **options)


class ImplicitMidpoint(ImplicitIntegrator):
    """Implicit midpoint: second order, symplectic, conserves the energy of a linear material."""

    name, order = "implicit_midpoint", 2

    def __init__(self, **options):
        super().__init__(0.5, **options)


INTEGRATORS = {c.name: c for c in (SymplecticEuler, Verlet, RK4, ImplicitEuler,
                                   ImplicitMidpoint)}
EXPLICIT = tuple(name for name, c in INTEGRATORS.items() if c.explicit)


ASSEMBLIES = ("atomic", "gather")


def make_integrator(spec, assembly: str = "atomic"):
    """An integrator from a scene's ``Integrator`` spec (or a method name).

    assembly: ``atomic`` (per-triangle scatter with atomics) or ``gather`` (one fused,
    deterministic kernel per step; symplectic Euler only).
    """
    method = spec if isinstance(spec, str) else spec.method
    if assembly == "gather":
        if method != "symplectic_euler":
            raise ValueError(f"gather assembly is implemented for symplectic_euler, not {method}")
        from .gather import GatherSymplecticEuler

        return GatherSymplecticEuler()
    if assembly != "atomic":
        raise ValueError(f"assembly must be one of {ASSEMBLIES}, got {assembly!r}")
    if isinstance(spec, str):
        return INTEGRATORS[spec]()
    cls = INTEGRATORS[spec.method]
    if cls.explicit:
        return cls()
    return cls(tolerance=spec.tolerance, max_newton=spec.max_newton,
               linear_solver=spec.linear_solver, max_linear=spec.max_linear)
