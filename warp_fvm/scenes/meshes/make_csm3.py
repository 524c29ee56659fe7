"""Write csm3.msh: the elastic beam of Turek & Hron's CSM3 benchmark as a gmsh 2.2 mesh with
physical groups (needs meshio).

The beam (Turek & Hron 2006): 0.35 m long from the cylinder (centre (0.2, 0.2), radius 0.05) to
its free end x = 0.6, 0.02 m thick (0.19 ≤ y ≤ 0.21); its left end is the arc of the cylinder
where the beam is attached, x = 0.2 + √(0.05² − (y − 0.2)²). A mapped structured mesh: row j of
nx × ny cells has y_j = 0.19 + 0.02 j/ny, and its vertices are spaced evenly in x from the arc
to x = 0.6, so the left column of vertices lies on the arc (its edges are chords of it, at most
r (1 − cos(asin(0.2)/ny)) from the arc: 6e-5 m at ny = 4, 1.6e-5 m at ny = 8). Each cell is split into two triangles
(``diagonal`` as in ``warp_fvm.rectangle``). ny must be even so that the tip point
A = (0.6, 0.2) is a vertex.

Physical groups: lines ``arc`` (the clamped end on the cylinder), ``tip`` (the free end),
``bottom``, ``top``; the surface ``beam``.

    python scenes/meshes/make_csm3.py [--cells 70 4] [--diagonal right] [--out csm3.msh]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

CENTRE, RADIUS = (0.2, 0.2), 0.05  # the cylinder [m]
TIP_X, Y_LOW, THICKNESS = 0.6, 0.19, 0.02  # the beam [m]
TIP_POINT = (TIP_X, CENTRE[1])  # point A [m]
SIDES = ("arc", "tip", "bottom", "top")


def arc_x(y):
    """x [m] of the cylinder's arc at height y [m] (its right half)."""
    return CENTRE[0] + np.sqrt(RADIUS**2 - (np.asarray(y) - CENTRE[1]) ** 2)


def csm3_mesh(nx: int, ny: int, diagonal: str = "right"):
    """The CSM3 beam as a ``TriMesh`` of nx × ny mapped cells, its sides named ``arc``,
    ``tip``, ``bottom``, ``top``."""
    from warp_fvm.core.mesh import build_mesh, rectangle

    if ny % 2:
        raise ValueError(f"ny must be even (the tip point A is a vertex), got {ny}")
    unit = rectangle(1.0, 1.0, cells=(nx, ny), diagonal=diagonal)
    s, t = unit.vertices[:, 0], unit.vertices[:, 1]
    y = Y_LOW + THICKNESS * t
    left = arc_x(y)
    x = left + s * (TIP_X - left)
    names = dict(zip(SIDES, ("left", "right", "bottom", "top")))
    return build_mesh(np.column_stack([x, y]), unit.triangles,
                      {ours: unit.side_vertices(theirs) for ours, theirs in names.items()})


def write_msh(path, nx: int, ny: int, diagonal: str = "right") -> Path:
    """Write the mesh of ``csm3_mesh`` as an ASCII gmsh 2.2 file with physical groups."""
    import meshio

    m = csm3_mesh(nx, ny, diagonal)
    lines = [m.sides[n] for n in SIDES]
    cells = [("triangle", m.triangles)] + [("line", e) for e in lines]
    body = len(SIDES) + 1
    tags = [np.full(len(m.triangles), body)] + [np.full(len(e), i + 1)
                                                for i, e in enumerate(lines)]
    field_data = {n: np.array([i + 1, 1]) for i, n in enumerate(SIDES)}
    field_data["beam"] = np.array([body, 2])
    points = np.column_stack([m.vertices, np.zeros(m.vertex_count)])
    mesh = meshio.Mesh(points, cells, cell_data={"gmsh:physical": tags,
                                                 "gmsh:geometrical": tags},
                       field_data=field_data)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meshio.write(path, mesh, file_format="gmsh22", binary=False)
    return path


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cells", type=int, nargs=2, default=[70, 4])
    p.add_argument("--diagonal", default="right", choices=("right", "left", "alternate"))
    p.add_argument("--out", type=Path, default=Path(__file__).with_name("csm3.msh"))
    a = p.parse_args()
    path = write_msh(a.out, *a.cells, a.diagonal)
    print(f"wrote {path}: {(a.cells[0] + 1) * (a.cells[1] + 1)} vertices, "
          f"{2 * a.cells[0] * a.cells[1]} triangles")


if __name__ == "__main__":
    main()
