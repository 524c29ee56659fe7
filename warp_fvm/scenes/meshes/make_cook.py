"""Write cook.msh: Cook's membrane as a gmsh 2.2 mesh with physical groups (needs meshio).

The tapered panel (0, 0), (0.48, 0.44), (0.48, 0.60), (0, 0.44) [m], mapped from a structured
grid of nx × ny cells (two triangles each). Physical groups: lines ``left`` (clamped edge),
``right`` (loaded edge), ``top``, ``bottom``, and the surface ``body``.

    python scenes/meshes/make_cook.py [--cells 16 8]
"""

import argparse
from pathlib import Path

import meshio
import numpy as np

from warp_fvm import rectangle


def cook(nx: int, ny: int):
    m = rectangle(1.0, 1.0, cells=(nx, ny), diagonal="right")
    s, t = m.vertices[:, 0], m.vertices[:, 1]
    y_low = 0.44 * s  # bottom edge from (0, 0) to (0.48, 0.44)
    y_high = 0.44 + 0.16 * s  # top edge from (0, 0.44) to (0.48, 0.60)
    points = np.column_stack([0.48 * s, y_low + t * (y_high - y_low), np.zeros_like(s)])
    return points, m


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--cells", type=int, nargs=2, default=[16, 8])
    p.add_argument("--out", type=Path, default=Path(__file__).with_name("cook.msh"))
    a = p.parse_args()
    points, m = cook(*a.cells)
    names = ["left", "right", "bottom", "top"]
    lines = [m.sides[n] for n in names]
    cells = [("triangle", m.triangles)] + [("line", e) for e in lines]
    tags = [np.full(len(m.triangles), 5)] + [np.full(len(e), i + 1) for i, e in enumerate(lines)]
    field_data = {n: np.array([i + 1, 1]) for i, n in enumerate(names)}
    field_data["body"] = np.array([5, 2])
    mesh = meshio.Mesh(points, cells, cell_data={"gmsh:physical": tags, "gmsh:geometrical": tags},
                       field_data=field_data)
    meshio.write(a.out, mesh, file_format="gmsh22", binary=False)
    print(f"wrote {a.out}: {len(points)} vertices, {len(m.triangles)} triangles")


if __name__ == "__main__":
    main()
