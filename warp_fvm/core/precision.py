"""Floating-point precision of a model: which Warp scalar holds which quantity.

``state``: positions x, velocities v, masses, traction loads and the time update
(v ← v + Δt a, x ← x + Δt v); ``compute``: the per-triangle rest data (D0⁻¹, corner vectors,
areas), F, P, Ψ and the nodal forces; ``accumulate``: the atomically summed nodal force array
(``compute`` unless given: a float64 accumulator under float32 element work measured no
better, ``benchmarks/precision.py``). ``float32`` and ``float64`` use one scalar for
both; ``mixed`` keeps the state in float64 and computes the element work in float32 (the edge
vectors x_j − x_i are formed in float64 before the cast, so F loses nothing to the absolute
size of the coordinates).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp


@dataclass(frozen=True)
class Precision:
    """A precision: ``name`` and the Warp scalars of the state and of the element computations."""

    name: str
    state: type
    compute: type
    accumulate: type | None = None  # the nodal force accumulator (default: ``compute``)

    @property
    def accumulator(self) -> type:
        """Warp scalar of the nodal force accumulator ``State.f``."""
        return self.accumulate or self.compute

    @property
    def state_np(self) -> type:
        """numpy scalar type of the state (x, v)."""
        return _NUMPY[self.state]

    @property
    def compute_np(self) -> type:
        """numpy scalar type of the element data and forces."""
        return _NUMPY[self.compute]


_NUMPY = {wp.float32: np.float32, wp.float64: np.float64}

PRECISIONS = {
    "float32": Precision("float32", wp.float32, wp.float32),
    "mixed": Precision("mixed", wp.float64, wp.float32),
    "float64": Precision("float64", wp.float64, wp.float64),
}


def get_precision(precision: str | Precision) -> Precision:
    """A ``Precision`` by name (``float32``, ``mixed``, ``float64``) or as given."""
    if isinstance(precision, Precision):
        return precision
    try:
        return PRECISIONS[precision]
    except KeyError:
        raise ValueError(f"precision must be one of {tuple(PRECISIONS)}, got {precision!r}") \
            from None
