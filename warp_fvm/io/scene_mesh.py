"""A scene's ``[mesh]`` table → ``TriMesh``: a mesh file (``path``, ``meshfile.py``), a
generated rectangle (``length``, ``height``, ``cells``, ``origin``, ``diagonal``) or inline
``vertices`` and ``triangles`` with named ``sides`` (lists of vertex indices)."""

from __future__ import annotations

from pathlib import Path

from ..core import mesh as meshlib
from ..errors import SceneError, format_value
from .schema import Table

SHAPES = ("rectangle", "triangles")
MAX_CELLS = meshlib.MAX_CELLS


def read_mesh_table(t: Table) -> tuple[meshlib.TriMesh, tuple[float, float]]:
    """The mesh of a scene's ``[mesh]`` table and its origin (the lower-left corner of its
    bounding box, or a rectangle's ``origin``) [m]."""
    if "path" in t.data:
        from .meshfile import read_mesh_file

        path = Path(t.string("path"))
        if not path.is_absolute() and t.source and not t.source.startswith("<"):
            path = Path(t.source).parent / path
        t.finish()
        mesh = read_mesh_file(path, t.source, t.key("path"))
        return mesh, tuple(float(c) for c in mesh.vertices.min(axis=0))
    shape = t.choice("shape", SHAPES, "rectangle")
    if shape == "rectangle":
        length = t.number("length", gt=0)
        height = t.number("height", gt=0)
        origin = t.numbers("origin", 2, [0.0, 0.0])
        cells = t.numbers("cells", 2, integer=True, ge=1)
        if cells[0] * cells[1] > MAX_CELLS:
            raise t.error("cells", f"at most {MAX_CELLS:,} cells", list(cells))
        diagonal = t.choice("diagonal", meshlib.DIAGONALS, "right")
        t.finish()
        try:
            return meshlib.rectangle(length, height, cells=cells, origin=origin, diagonal=diagonal), origin
        except SceneError as exc:
            raise SceneError(str(exc), t.source, None) from None
    vertices = _number_rows(t, "vertices", "vertices are [x, y] pairs of numbers [m]",
                            integer=False)
    triangles = _number_rows(t, "triangles", "triangles are [i, j, k] triples of vertex "
                             "indices", integer=True)
    sides = t.table("sides") or Table({}, t.key("sides"), t.source)
    sets = {}
    for name in sides.data:
        v = sides.raw(name)
        if not isinstance(v, list) or not all(isinstance(i, int) and not isinstance(i, bool)
                                              for i in v):
            raise sides.error(name, "must be a list of vertex indices", v)
        sets[name] = v
    t.finish()
    mesh = meshlib.build_mesh(vertices, triangles, None, t.source, t.path)
    for name, v in sets.items():
        if name == "boundary":
            raise sides.error(name, "'boundary' is reserved for all boundary edges", v)
        if any(i < 0 or i >= mesh.vertex_count for i in v):
            raise sides.error(name, f"indices must be in [0, {mesh.vertex_count - 1}]", v)
    mesh = meshlib.build_mesh(mesh.vertices, mesh.triangles, sets, t.source, t.path)
    return mesh, tuple(float(c) for c in mesh.vertices.min(axis=0))


def _number_rows(t: Table, name: str, what: str, *, integer: bool):
    """An inline mesh array, refused here when numpy would convert it silently or overflow:
    an entry that is a string or a boolean, or a coordinate too large for a float (shapes and
    the rest are checked by ``build_mesh``)."""
    rows = t.raw(name)
    if not isinstance(rows, list):
        return rows
    for i, row in enumerate(rows):
        for x in row if isinstance(row, list) else (row,):
            if isinstance(x, (bool, str, dict)):
                kind = {bool: "a boolean", str: "a string", dict: "a table"}[type(x)]
                raise SceneError(f"entry {i} = {format_value(row)[:40]} holds {kind}; "
                                 f"{what}", t.source, t.key(name))
            if not integer and isinstance(x, int) and abs(x) > 1e300:
                raise SceneError(f"entry {i} holds a coordinate beyond 1e300", t.source,
                                 t.key(name))
    return rows
