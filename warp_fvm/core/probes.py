"""Probes: material points whose displacement x − X the series records."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Probe:
    """A tracked material point: its displacement is Σ_k w_k (x − X)_{v_k} over ``vertices``
    v_k (global indices) with ``weights`` w_k (summing to 1)."""

    point: tuple[float, float]  # material coordinates [m]
    vertices: tuple[int, ...]
    weights: tuple[float, ...]

    def offset(self, by: int) -> "Probe":
        """The same probe with its vertex indices shifted (a stacked variant)."""
        return Probe(self.point, tuple(v + by for v in self.vertices), self.weights)

    def displacement(self, x: np.ndarray, rest: np.ndarray, base: int = 0) -> np.ndarray:
        """u [m], float64 [2], from positions ``x`` (indexed by vertex − ``base``: an array, or
        a mapping of the probe's vertices) and rest positions ``rest`` [n, 2]."""
        terms = [w * (np.asarray(x[v - base], dtype=np.float64) - rest[v])
                 for v, w in zip(self.vertices, self.weights)]
        u = terms[0]
        for term in terms[1:]:
            u = u + term
        return u


def nearest_vertex(mesh, point) -> int:
    """Index of the vertex of ``mesh`` nearest ``point`` in material coordinates."""
    return int(np.argmin(np.sum((mesh.vertices - np.asarray(point)) ** 2, axis=1)))


def probe_at(mesh, point) -> Probe:
    """The probe of ``point`` on ``mesh``: its nearest vertex."""
    return Probe(tuple(float(c) for c in point), (nearest_vertex(mesh, point),), (1.0,))
