"""Tetrahedral meshes in material coordinates, their validation, named boundary sets and a box
mesher.

A mesh is ``vertices`` [n, 3] (m) and ``tets`` [m, 4] (vertex indices, positively oriented:
det[X₁ − X₀ | X₂ − X₀ | X₃ − X₀] > 0). Its boundary faces are the faces used by exactly one
tetrahedron, oriented with the outward normal by the right-hand rule. For a positive tet
(a, b, c, d) the outward faces are (b, c, d), (a, d, c), (a, b, d), (a, c, b): face q is the
face opposite vertex q. A *side* is a named set of boundary faces [k, 3]; every mesh has the
side ``boundary`` (all boundary faces); the box mesher adds ``left``/``right`` (x = x₀, x₀ + lx),
``bottom``/``top`` (y) and ``back``/``front`` (z).

The box mesher splits each of the nx × ny × nz hexahedral cells into 6 tetrahedra along a
main diagonal (Kuhn/Freudenthal: one tet per permutation of the axes, the path corner → corner +
e_π₀ → + e_π₁ → + e_π₂). ``pattern="kuhn"`` uses the same diagonal in every cell;
``"mirrored"`` (the default) mirrors the cell of index (i, j, k) in each axis whose index is
odd, so the mesh is symmetric about the box's mid-planes when the cell counts are even (no
spurious coupling of bending in y and z, or of bending and twist, in a symmetric beam). Either
way two neighbouring cells cut their shared face along the same diagonal: the mesh is
conforming.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

MAX_TET_CELLS = 5_000_000  # box cells (30M tets)
FACE_OF_CORNER = ((1, 2, 3), (0, 3, 2), (0, 1, 3), (0, 2, 1))  # outward face opposite corner q
BOX_PATTERNS = ("mirrored", "kuhn")
BOX_SIDES = ("left", "right", "bottom", "top", "back", "front")  # (axis, low/high) pairs
RELATIVE_VOLUME_TOL = 1e-12  # a tet smaller than this × (its longest edge)³ is degenerate


@dataclass(frozen=True)
class TetMesh:
    """A validated tetrahedral mesh.

    vertices: material positions X [m], shape [vertex_count, 3], float64.
    tets: vertex indices, positively oriented, shape [tet_count, 4], int32.
    sides: boundary-face sets by name, each shape [k, 3], int32, outward oriented.
    """

    vertices: np.ndarray
    tets: np.ndarray
    sides: dict[str, np.ndarray] = field(default_factory=dict)
    dim = 3

    @property
    def vertex_count(self) -> int:
        return len(self.vertices)

    @property
    def tet_count(self) -> int:
        return len(self.tets)

    @property
    def boundary_faces(self) -> np.ndarray:
        """All boundary faces, outward oriented, shape [k, 3]."""
        return self.sides["boundary"]

    def side_vertices(self, name: str) -> np.ndarray:
        """Sorted unique vertex indices of the side ``name``."""
        return np.unique(self.sides[name])


def tet_volumes(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """V = det[X₁ − X₀ | X₂ − X₀ | X₃ − X₀] / 6 [m³], positive for positive tets, [tet_count]."""
    x0 = vertices[tets[:, 0]]
    a, b, c = (vertices[tets[:, q]] - x0 for q in (1, 2, 3))
    return np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0


def contains(vertices: np.ndarray, tets: np.ndarray, point, tolerance: float = 1e-9) -> bool:
    """Whether ``point`` [m] lies in a tet: its barycentric coordinates λ (X₀ + [X₁ − X₀ | X₂ −
    X₀ | X₃ − X₀] λ₁₂₃ = point, λ₀ = 1 − Σ λ₁₂₃) all ≥ −``tolerance`` in one of them."""
    x0 = vertices[tets[:, 0]]
    edges = np.stack([vertices[tets[:, q]] - x0 for q in (1, 2, 3)], axis=2)  # [T, 3, 3]
    lam = np.linalg.solve(edges, (np.asarray(point, dtype=np.float64) - x0)[..., None])[..., 0]
    return bool(np.any((lam >= -tolerance).all(axis=1) & (lam.sum(axis=1) <= 1 + tolerance)))


def boundary_faces(tets: np.ndarray) -> np.ndarray:
    """Faces used by exactly one tet, oriented outward as in that tet, shape [k, 3]; ValueError
    where a face is shared by more than two tets (not a manifold solid)."""
    return boundary_faces_and_owners(tets)[0]


def outward_faces(tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every tet's four outward faces (``FACE_OF_CORNER``) and the tet of each, shapes
    [4 tet_count, 3] and [4 tet_count]."""
    return (np.concatenate([tets[:, list(f)] for f in FACE_OF_CORNER]),
            np.tile(np.arange(len(tets)), len(FACE_OF_CORNER)))


def boundary_faces_and_owners(tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(``boundary_faces``, the tet owning each face [k])."""
    faces, owner = outward_faces(tets)
    keys = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    if counts.size and counts.max() > 2:
        raise ValueError(f"{int((counts > 2).sum())} faces are shared by more than two tets")
    once = counts[inverse.ravel()] == 1
    return faces[once].astype(np.int32), owner[once]


def check_tets(vertices: np.ndarray, tets: np.ndarray) -> None:
    """ValueError (one line, naming the first bad tet) for bad shapes, indices out of range,
    vertices no tet uses, non-finite coordinates, inverted (V < 0) or degenerate (|V| ≤ tol ·
    h³) tets, a tet given twice, and two tets on the same side of a face they share
    (overlapping: a positive tet's outward faces, ``FACE_OF_CORNER``, meet a neighbour's with
    the opposite orientation)."""
    if vertices.ndim != 2 or vertices.shape[1] != 3 or not len(vertices):
        raise ValueError(f"vertices must have shape [n, 3], got {vertices.shape}")
    if tets.ndim != 2 or tets.shape[1] != 4 or not len(tets):
        raise ValueError(f"tets must have shape [m, 4], got {tets.shape}")
    if not np.isfinite(vertices).all():
        raise ValueError("vertex coordinates must be finite")
    if tets.min() < 0 or tets.max() >= len(vertices):
        raise ValueError(f"tet vertex indices must be in [0, {len(vertices) - 1}]")
    unused = np.setdiff1d(np.arange(len(vertices)), tets.ravel())
    if unused.size:  # it would have no mass (a mesh file's stray points are dropped on reading)
        raise ValueError(f"vertex {unused[0]} is used by no tet ({unused.size} such)")
    volume = tet_volumes(vertices, tets)
    edges = np.stack([vertices[tets[:, i]] - vertices[tets[:, j]]
                      for i, j in itertools.combinations(range(4), 2)], axis=1)
    h = np.linalg.norm(edges, axis=2).max(axis=1)
    degenerate = np.abs(volume) <= RELATIVE_VOLUME_TOL * h ** 3
    if degenerate.any():
        e = int(np.flatnonzero(degenerate)[0])
        raise ValueError(f"tet {e} {tets[e].tolist()} is degenerate (volume {volume[e]:.3g} m³; "
                         f"{int(degenerate.sum())} such)")
    inverted = volume < 0
    if inverted.any():
        e = int(np.flatnonzero(inverted)[0])
        raise ValueError(f"tet {e} {tets[e].tolist()} is inverted (volume {volume[e]:.3g} m³ < 0;"
                         f" {int(inverted.sum())} such)")
    for what, keys, owner in (("repeats", np.sort(tets, axis=1), np.arange(len(tets))),
                              ("overlaps", *_oriented_faces(tets))):
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        again = np.flatnonzero(first[inverse.ravel()] != np.arange(len(keys)))
        if again.size:
            j, i = owner[again[0]], owner[first[inverse.ravel()[again[0]]]]
            raise ValueError(f"tet {j} {tets[j].tolist()} {what} tet {i} {tets[i].tolist()}"
                             + ("" if what == "repeats" else " (on the same side of their face "
                                f"{keys[again[0]].tolist()})"))


def _oriented_faces(tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``outward_faces``, each rotated to start at its least vertex (orientation kept)."""
    faces, owner = outward_faces(tets)
    shift = np.argmin(faces, axis=1)[:, None] + np.arange(3)
    return np.take_along_axis(faces, shift % 3, axis=1), owner


def build_tet_mesh(vertices, tets, sides: dict[str, np.ndarray] | None = None) -> TetMesh:
    """A validated ``TetMesh`` (``check_tets``) with the side ``boundary`` and the given sides
    (boundary-face arrays [k, 3])."""
    X = np.ascontiguousarray(vertices, dtype=np.float64)
    T = np.ascontiguousarray(tets, dtype=np.int64)
    check_tets(X, T)
    all_sides = {"boundary": boundary_faces(T)}
    for name, faces in (sides or {}).items():
        all_sides[name] = np.ascontiguousarray(faces, dtype=np.int32).reshape(-1, 3)
    return TetMesh(X, T.astype(np.int32), all_sides)


def box(lx: float, ly: float, lz: float, *, cells: tuple[int, int, int],
        origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
        pattern: str = "mirrored") -> TetMesh:
    """The box [x₀, x₀ + lx] × [y₀, y₀ + ly] × [z₀, z₀ + lz] [m] in nx × ny × nz cells of 6 tets
    (module docstring: ``pattern``), with the sides left/right, bottom/top, back/front."""
    if pattern not in BOX_PATTERNS:
        raise ValueError(f"pattern must be one of {BOX_PATTERNS}, got {pattern!r}")
    size = (float(lx), float(ly), float(lz))
    n = tuple(int(c) for c in cells)
    if len(n) != 3 or min(n) < 1 or not all(math.isfinite(s) and s > 0 for s in size):
        raise ValueError(f"box needs sizes > 0 and cells >= 1, got {size}, {cells}")
    if math.prod(n) > MAX_TET_CELLS:
        raise ValueError(f"box has at most {MAX_TET_CELLS:,} cells, got {math.prod(n):,}")
    axes = [np.linspace(o, o + s, c + 1) for o, s, c in zip(origin, size, n)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    index = np.arange(grid.shape[0]).reshape(n[0] + 1, n[1] + 1, n[2] + 1)
    corner = index[:-1, :-1, :-1].ravel()
    stride = np.array([(n[1] + 1) * (n[2] + 1), n[2] + 1, 1])
    cell = np.stack(np.meshgrid(*[np.arange(c) for c in n], indexing="ij"), axis=-1).reshape(-1, 3)
    flip = cell % 2 if pattern == "mirrored" else np.zeros_like(cell)  # mirrored axes per cell
    tets = []
    for perm in itertools.permutations(range(3)):
        local = flip.copy()  # the path starts at the (mirrored) corner and flips one axis a step
        path = [corner + local @ stride]
        for axis in perm:
            local[:, axis] = 1 - local[:, axis]
            path.append(corner + local @ stride)
        tets.append(np.stack(path, axis=1))
    tets = np.concatenate(tets)
    negative = tet_volumes(grid, tets) < 0  # odd permutations and mirrors: swap two corners
    tets[negative] = tets[negative][:, [0, 2, 1, 3]]
    faces = boundary_faces(tets)
    sides = {}
    for q, name in enumerate(BOX_SIDES):
        axis, value = q // 2, axes[q // 2][-1 if q % 2 else 0]
        on = np.all(grid[faces][:, :, axis] == value, axis=1)
        sides[name] = faces[on]
    return build_tet_mesh(grid, tets, sides)

