"""Triangle meshes in material coordinates, their validation and named boundary sets.

A mesh is ``vertices`` [n, 2] (m) and ``triangles`` [m, 3] (vertex indices, counter-clockwise).
A *side* is a named set of boundary edges [k, 2]; its vertex set is the union of the edges' end
points. Every mesh has the side ``boundary`` (all boundary edges); the rectangle generator adds
``left``, ``right``, ``bottom`` and ``top``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from ..errors import SceneError

DIAGONALS = ("right", "left", "alternate")
MAX_CELLS = 20_000_000  # rectangle cells (40M triangles: about 2.5 GB of device data)


@dataclass(frozen=True)
class TriMesh:
    """A validated triangle mesh.

    vertices: material positions X [m], shape [vertex_count, 2], float64.
    triangles: vertex indices, counter-clockwise, shape [triangle_count, 3], int32.
    sides: boundary-edge sets by name, each shape [k, 2], int32, oriented counter-clockwise
        (the body lies to the left of each edge).
    """

    vertices: np.ndarray
    triangles: np.ndarray
    sides: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def vertex_count(self) -> int:
        return len(self.vertices)

    @property
    def triangle_count(self) -> int:
        return len(self.triangles)

    def side_vertices(self, name: str) -> np.ndarray:
        """Sorted unique vertex indices of the side ``name``."""
        return np.unique(self.sides[name])


def signed_areas(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """A_t = ½ (X_j − X_i) × (X_k − X_i) [m²], positive for counter-clockwise triangles."""
    a = vertices[triangles[:, 1]] - vertices[triangles[:, 0]]
    b = vertices[triangles[:, 2]] - vertices[triangles[:, 0]]
    return 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])


def boundary_edges(triangles: np.ndarray) -> np.ndarray:
    """Edges used by exactly one triangle, oriented as in that triangle, shape [k, 2]."""
    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    keys = np.sort(edges, axis=1)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    return edges[counts[inverse.ravel()] == 1].astype(np.int32)


def build_mesh(vertices, triangles, side_vertex_sets: dict[str, np.ndarray] | None = None,
               source: str | None = None, key: str = "mesh",
               side_edges: dict[str, np.ndarray] | None = None) -> TriMesh:
    """Validate raw arrays and build a ``TriMesh``.

    side_vertex_sets: name → vertex indices; the side's edges are the boundary edges with both end
    points in the set. side_edges: name → edges [k, 2], each of which must be a boundary edge.
    Raises ``SceneError`` naming ``source`` and ``key`` on any defect.
    """

    def fail(message: str, sub: str = "") -> SceneError:
        return SceneError(message, source, f"{key}.{sub}" if sub else key)

    try:
        X = np.asarray(vertices, dtype=np.float64)
        T = np.asarray(triangles)
    except (TypeError, ValueError) as exc:
        raise fail(f"vertices and triangles must be numeric arrays ({exc})") from None
    if X.ndim != 2 or X.shape[1] != 2 or len(X) < 3:
        raise fail(f"must be a list of at least 3 [x, y] pairs, got shape {X.shape}", "vertices")
    if T.ndim != 2 or T.shape[1] != 3 or len(T) < 1:
        raise fail(f"must be a list of [i, j, k] triples, got shape {T.shape}", "triangles")
    if not np.issubdtype(T.dtype, np.integer):
        raise fail("indices must be integers", "triangles")
    bad = np.flatnonzero(~np.isfinite(X).all(axis=1))
    if bad.size:
        raise fail(f"vertex {bad[0]} has a non-finite coordinate {X[bad[0]].tolist()}", "vertices")
    bad = np.flatnonzero(((T < 0) | (T >= len(X))).any(axis=1))
    if bad.size:
        raise fail(f"triangle {bad[0]} = {T[bad[0]].tolist()} has an index outside "
                   f"[0, {len(X) - 1}]", "triangles")
    T = T.astype(np.int32)
    s = np.sort(T, axis=1)
    bad = np.flatnonzero((s[:, 0] == s[:, 1]) | (s[:, 1] == s[:, 2]))
    if bad.size:
        raise fail(f"triangle {bad[0]} = {T[bad[0]].tolist()} repeats a vertex", "triangles")
    _, first, counts = np.unique(s, axis=0, return_index=True, return_counts=True)
    if (counts > 1).any():
        t = first[np.argmax(counts > 1)]
        raise fail(f"triangle {t} = {T[t].tolist()} appears more than once", "triangles")
    area = signed_areas(X, T)
    scale = max(float(np.ptp(X, axis=0).max()), np.finfo(float).tiny)
    tiny = 1e-12 * scale * scale
    bad = np.flatnonzero(np.abs(area) <= tiny)
    if bad.size:
        raise fail(f"triangle {bad[0]} = {T[bad[0]].tolist()} has zero area", "triangles")
    bad = np.flatnonzero(area < 0)
    if bad.size:
        raise fail(f"triangle {bad[0]} = {T[bad[0]].tolist()} is clockwise (area "
                   f"{area[bad[0]]:.3g}); list its vertices counter-clockwise", "triangles")
    unused = np.setdiff1d(np.arange(len(X)), T.ravel())
    if unused.size:
        raise fail(f"vertex {unused[0]} is not used by any triangle", "vertices")
    edges = np.sort(np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), axis=1)
    keys, counts = np.unique(edges, axis=0, return_counts=True)
    if (counts > 2).any():
        e = keys[np.argmax(counts > 2)]
        raise fail(f"edge {e.tolist()} is shared by more than two triangles (non-manifold)",
                   "triangles")
    # Two triangles on one edge must traverse it in opposite directions (consistent orientation).
    directed = np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]])
    _, dcounts = np.unique(directed, axis=0, return_counts=True)
    if (dcounts > 1).any():
        raise fail("two triangles traverse an edge in the same direction (folded mesh)",
                   "triangles")

    bnd = boundary_edges(T)
    sides = {"boundary": bnd}
    for name, verts in (side_vertex_sets or {}).items():
        member = np.zeros(len(X), dtype=bool)
        member[np.asarray(verts, dtype=np.int64)] = True
        sides[name] = bnd[member[bnd[:, 0]] & member[bnd[:, 1]]]
    if side_edges:
        index = {tuple(sorted(e)): i for i, e in enumerate(bnd.tolist())}
        for name, edges in side_edges.items():
            rows = []
            for e in np.asarray(edges, dtype=np.int64).reshape(-1, 2).tolist():
                if tuple(sorted(e)) not in index:
                    raise fail(f"side '{name}' has edge {e}, which is not on the mesh boundary",
                               "sides")
                rows.append(index[tuple(sorted(e))])
            sides[name] = bnd[sorted(set(rows))]
    return TriMesh(X, T, sides)


def rectangle(length: float, height: float, *, cells=(1, 1), origin=(0.0, 0.0),
              diagonal: str = "right") -> TriMesh:
    """Rectangle [x0, x0+length] × [y0, y0+height] [m] split into nx × ny cells, two triangles
    each; origin (x0, y0) is the lower-left corner.

    diagonal: ``right`` cuts each cell from lower-left to upper-right, ``left`` from lower-right to
    upper-left, ``alternate`` switches between the two in a checkerboard.
    Vertex (ix, iy) has index iy·(nx+1) + ix.
    """
    for name, value in (("length", length), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
                math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number of metres > 0, got {value!r}")
    if not all(isinstance(c, numbers.Real) and math.isfinite(c) for c in origin):
        raise ValueError(f"origin must be two finite numbers [m], got {origin!r}")
    nx, ny = int(cells[0]), int(cells[1])
    if nx < 1 or ny < 1:
        raise ValueError(f"cells must be >= 1, got {[nx, ny]}")
    if nx * ny > MAX_CELLS:
        raise ValueError(f"at most {MAX_CELLS:,} cells, got {nx} x {ny}")
    if diagonal not in DIAGONALS:
        raise ValueError(f"diagonal must be one of {DIAGONALS}, got {diagonal!r}")
    xs = origin[0] + length * np.arange(nx + 1) / nx
    ys = origin[1] + height * np.arange(ny + 1) / ny
    gx, gy = np.meshgrid(xs, ys)
    vertices = np.column_stack([gx.ravel(), gy.ravel()])
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny))
    ix, iy = ix.ravel(), iy.ravel()
    ll = iy * (nx + 1) + ix  # lower-left corner of each cell
    lr, ul, ur = ll + 1, ll + nx + 1, ll + nx + 2
    if diagonal == "right":
        cut_right = np.ones_like(ll, dtype=bool)
    elif diagonal == "left":
        cut_right = np.zeros_like(ll, dtype=bool)
    else:
        cut_right = (ix + iy) % 2 == 0
    t1 = np.where(cut_right[:, None], np.column_stack([ll, lr, ur]), np.column_stack([ll, lr, ul]))
    t2 = np.where(cut_right[:, None], np.column_stack([ll, ur, ul]), np.column_stack([lr, ur, ul]))
    triangles = np.stack([t1, t2], axis=1).reshape(-1, 3)
    vid = np.arange(len(vertices)).reshape(ny + 1, nx + 1)
    sides = {"left": vid[:, 0], "right": vid[:, -1], "bottom": vid[0, :], "top": vid[-1, :]}
    return build_mesh(vertices, triangles, sides)
