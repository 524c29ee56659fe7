"""Probes: material points whose displacement x − X the series records.

A probe at a material point p follows the linear (P1) interpolation of the vertex displacements
of the triangle that contains p: u(p) = Σ_k λ_k u_k with λ the barycentric coordinates of p
(``probe_at``). A point within ``tolerance`` × the body's size of a vertex is that vertex alone
(weight exactly 1, so its values are those of the vertex bit for bit); one on an edge uses the
edge's two vertices. A point outside the body raises ``ValueError`` (``outside="error"``, what
scene files get: exit 2) or follows the nearest point of the boundary (``outside="snap"``,
the default, used for the default probe at the middle of the right end).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TOLERANCE = 1e-9  # relative to the body's bounding-box diagonal
_CHUNK = 1 << 20  # triangles tested at once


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


def containing_triangle(mesh, point) -> tuple[int, np.ndarray] | None:
    """(triangle, barycentric coordinates [3]) of a triangle of ``mesh`` containing ``point``
    (the first one, for a point on a shared edge), or None."""
    X, T, p = mesh.vertices, mesh.triangles, np.asarray(point, dtype=np.float64)
    for lo in range(0, len(T), _CHUNK):
        tri = T[lo:lo + _CHUNK]
        a, b, c = X[tri[:, 0]], X[tri[:, 1]], X[tri[:, 2]]
        e1, e2, d = b - a, c - a, p - a
        det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        s = (d[:, 0] * e2[:, 1] - d[:, 1] * e2[:, 0]) / det
        t = (e1[:, 0] * d[:, 1] - e1[:, 1] * d[:, 0]) / det
        w = np.column_stack([1.0 - s - t, s, t])
        inside = np.flatnonzero(w.min(axis=1) >= -1e-12)
        if len(inside):
            return lo + int(inside[0]), w[inside[0]]
    return None


def nearest_boundary_point(mesh, point) -> tuple[int, int, float, float]:
    """The point of the boundary nearest ``point``: (a, b, s, distance [m]) with the point
    (1 − s) X_a + s X_b on the boundary edge (a, b)."""
    from .mesh import boundary_edges

    X, p = mesh.vertices, np.asarray(point, dtype=np.float64)
    edges = boundary_edges(mesh.triangles)
    a, b = X[edges[:, 0]], X[edges[:, 1]]
    ab = b - a
    s = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    dist = np.linalg.norm(a + s[:, None] * ab - p, axis=1)
    i = int(np.argmin(dist))
    return int(edges[i, 0]), int(edges[i, 1]), float(s[i]), float(dist[i])


def _size(mesh) -> float:
    X = mesh.vertices
    return float(np.linalg.norm(X.max(axis=0) - X.min(axis=0))) or 1.0


def probe_at(mesh, point, *, outside: str = "snap", tolerance: float = TOLERANCE) -> Probe:
    """The probe of material point ``point`` [m] on ``mesh`` (see the module docstring).

    outside: ``"error"`` (ValueError naming the distance and the nearest boundary point) or
    ``"snap"`` (follow the nearest boundary point)."""
    if outside not in ("error", "snap"):
        raise ValueError(f"outside must be 'error' or 'snap', not {outside!r}")
    X, p = mesh.vertices, np.asarray(point, dtype=np.float64)
    key = tuple(float(c) for c in point)
    tol = tolerance * _size(mesh)
    v = nearest_vertex(mesh, p)
    if np.linalg.norm(X[v] - p) <= tol:
        return Probe(key, (v,), (1.0,))
    hit = containing_triangle(mesh, p)
    if hit is not None:
        tri, w = hit
        keep = np.abs(w) > 1e-12  # a point on an interior edge: its two vertices
        w = np.where(keep, w, 0.0)
        w = w / w.sum()
        return Probe(key, tuple(int(i) for i in mesh.triangles[tri][keep]),
                     tuple(float(x) for x in w[keep]))
    a, b, s, dist = nearest_boundary_point(mesh, p)
    if dist > tol and outside == "error":
        q = (1.0 - s) * X[a] + s * X[b]
        raise ValueError(f"is outside the body, {dist:.4g} m from its nearest boundary point "
                         f"[{q[0]:.6g}, {q[1]:.6g}]")
    length = float(np.linalg.norm(X[b] - X[a]))
    if s * length <= tol:
        return Probe(key, (a,), (1.0,))
    if (1.0 - s) * length <= tol:
        return Probe(key, (b,), (1.0,))
    return Probe(key, (a, b), (1.0 - s, s))
