"""Time integrators: orchestration of kernel launches only (the kernels live in ``kernels.py``)."""

from __future__ import annotations

import warp as wp

from .model import Model, State


class SymplecticEuler:
    """Semi-implicit Euler (seed §3.4): v ← v + Δt a(x), then x ← x + Δt v. First order,
    symplectic, stable for Δt below about 2/ω_max. One elastic evaluation per step."""

    name = "symplectic_euler"

    def step(self, model: Model, state_in: State, state_out: State, dt: float) -> None:
        """Advance one step. ``state_out`` may be ``state_in`` (in-place update).

        Forces accumulate in ``state_in.f``, which the integrate kernel leaves zeroed.
        """
        k, dev = model.k, model.device
        if model.traction_count:
            wp.launch(k.apply_tractions, model.traction_count,
                      inputs=[model.loads, model.wp_scalar(dt)], device=dev)
        wp.launch(k.elastic_forces, model.triangle_count,
                  inputs=[model.elements, state_in.x, state_in.f], device=dev)
        wp.launch(k.symplectic_euler, model.vertex_count,
                  inputs=[model.nodes, model.loads, model.wp_scalar(dt), state_in.x, state_in.v,
                          state_in.f, state_out.x, state_out.v], device=dev)


INTEGRATORS = {SymplecticEuler.name: SymplecticEuler}
