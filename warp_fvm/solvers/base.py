"""``Solver``: advances a ``State`` of a ``Model`` by one time step, the Newton way.

    solver = SymplecticEuler(model)
    state_0, state_1 = model.state(), model.state()
    solver.init_state(state_0); solver.init_state(state_1)
    for _ in range(steps):
        solver.step(state_0, state_1, dt)      # (state_in, state_out, dt, control=None)
        state_0, state_1 = state_1, state_0

``step`` only orchestrates kernel launches (kernels live in ``core/kernels.py`` and the
solvers' ``*_kernels.py``); the explicit solvers launch a fixed sequence whose time comes from
the device clock, so a captured graph replays them. ``state_out`` may be ``state_in`` for every
solver but ``GatherSymplecticEuler``.
"""

from __future__ import annotations

import math
import numbers
from typing import ClassVar

import warp as wp

from ..core import stability


def check_dt(dt) -> None:
    """ValueError unless the time step ``dt`` [s] is a finite number > 0."""
    if not isinstance(dt, numbers.Real) or isinstance(dt, bool) or not (
            math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite number of seconds > 0, got {dt!r}")


class Solver:
    """Base of the time integrators: ``name`` (the scene's ``integrator.method``), ``explicit``,
    ``order`` (of accuracy in time)."""

    name: ClassVar[str]
    explicit: ClassVar[bool] = True
    order: ClassVar[int]
    in_place: ClassVar[bool] = True  # state_out may be state_in

    def __init__(self, model):
        self.model = model
        self.stats = None  # implicit solvers: Newton and Krylov counts

    def init_state(self, state) -> None:
        """Prepare a state for this solver (allocate or derive what it keeps in the state)."""

    def step(self, state_in, state_out, dt: float, control=None) -> None:
        raise NotImplementedError

    def critical_dt(self) -> float:
        """Predicted largest stable step [s] of this method (of symplectic Euler for the
        implicit ones, which are stable beyond it)."""
        method = self.name if self.explicit else "symplectic_euler"
        return stability.critical_dt(self.model.omega_max, method)

    # -- shared launches -----------------------------------------------------------------------
    def _control(self, control):
        return (control if control is not None else self.model.no_control).arrays(self.model.k)

    def _elastic_forces(self, x, f) -> None:
        self.model.launch_forces(x, f)

    def _advance_tractions(self, weight: float, dt: float, f_in, v, state_out) -> None:
        """Work weight Δt f_in · v, then ``state_out.f_ext`` at the new time."""
        m = self.model
        if m.loaded_count:
            wp.launch(m.k.advance_tractions, m.loaded_count,
                      inputs=[m.loads, m.nodes, m.k.S(weight), m.k.S(dt), f_in, v,
                              state_out.arrays(m.k)], device=m.device)
