"""3D scene files: a ``[mesh]`` of tetrahedra → a validated, immutable ``Scene3D``.

``parse_scene`` hands a scene here when its ``[mesh]`` has ``box`` or ``tets``. The schema is
the 2D one with 3-vectors:

    [mesh]        box = [lx, ly, lz] (m), cells = [nx, ny, nz], origin = [x, y, z]
                  (6 tets per cell; sides left/right, bottom/top, back/front), or
                  path = a mesh file with tetra cells (gmsh physical surfaces → sides,
                  ``meshfile3d.py``), or inline
                  vertices = [[x, y, z], ...], tets = [[i, j, k, l], ...] and
                  [mesh.sides] name = [vertex indices] (a side: the boundary faces whose three
                  vertices are all listed)
    [material]    model, young, poisson, density (plane must be "strain": the 3D law)
    [time]        dt (or "auto"), duration, output_every or usd_fps
    [integrator]  method (symplectic_euler, verlet, rk4), safety, energy_growth
    [gravity]     acceleration = [gx, gy, gz];  [damping] mass = c
    [[fixed]]     side;  [[traction]] side, value = [tx, ty, tz] (Pa), start, stop
    [initial]     stretch = [sx, sy, sz], velocity = [vx, vy, vz], origin = [x, y, z]
    [probe]       point = [x, y, z] inside the body (the displacement of the vertex nearest it);
                  several as [[probe]] with ``name``: columns probe_<name>_ux, _uy, _uz

2D-only keys (``TWO_D_ONLY``: the rectangle keys, ``[scheme]``,
``until_static``, implicit-solver settings) are refused with a line
saying so, like every unknown key (exit 2).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core import tetmesh
from ..core.builder import TractionLoad
from ..core.materials import MODELS, Material, material_class
from ..core.precision import PRECISIONS
from ..errors import SceneError
from .layout import MAX_NAME_LENGTH, safe_name
from .scene_sections import read_damping, read_gravity, read_supports, read_time
from .schema import Table

METHODS_3D = ("symplectic_euler", "verlet", "rk4")
TWO_D_ONLY = {
    "mesh": ("shape", "length", "height", "diagonal", "triangles"),
    "time": ("until_static", "static_tolerance"),
    "integrator": ("tolerance", "max_newton", "linear_solver", "max_linear", "preconditioner"),
    "": ("scheme",),
}


@dataclass(frozen=True)
class Time3D:
    dt: float | None  # step [s]; None for "auto" until resolved (``run3d.resolve_dt``)
    duration: float  # simulated time [s]
    output_every: int  # steps per output frame
    usd_fps: float | None = None  # asked output frames per simulated second

    @property
    def steps(self) -> int:
        """duration / dt rounded to the nearest integer (at least 1)."""
        if self.dt is None:
            raise ValueError("time.dt = 'auto' is not resolved yet")
        return max(1, int(round(self.duration / self.dt)))


@dataclass(frozen=True)
class Scene3D:
    """A validated 3D scene (module docstring); vectors are 3-tuples [SI units]."""

    name: str
    source: str
    precision: str
    mesh: tetmesh.TetMesh
    origin: tuple[float, float, float]  # reference point of the initial stretch [m]
    material: Material
    time: Time3D
    method: str  # explicit integrator
    safety: float  # dt = "auto": safety × the predicted critical step
    energy_growth: float  # failure bar of the energy check (sim/checks.py)
    gravity: tuple[float, float, float] | None
    damping: float
    fixed: tuple[str, ...]
    tractions: tuple[TractionLoad, ...]
    stretch: tuple[float, float, float]
    velocity: tuple[float, float, float]
    probe: tuple[float, float, float]
    dt_auto: bool = False
    raw: dict = field(repr=False, compare=False, default_factory=dict)
    more_probes: tuple[tuple[str, tuple[float, float, float]], ...] = ()  # (name, point) [m]
    dim = 3


def is_3d(data: dict, source: str = "<scene>") -> bool:
    """Whether a parsed scene's ``[mesh]`` is tetrahedral: ``box``, ``tets``, or a ``path`` to
    a mesh file with tetra cells (``meshfile3d.is_tet_file``)."""
    mesh = data.get("mesh") if isinstance(data, dict) else None
    if not isinstance(mesh, dict):
        return False
    if "box" in mesh or "tets" in mesh:
        return True
    if isinstance(mesh.get("path"), str) and mesh["path"].strip():
        from .meshfile3d import is_tet_file

        return is_tet_file(mesh_file_path(mesh["path"], source), source)
    return False


def mesh_file_path(text: str, source: str) -> Path:
    """A ``mesh.path``, relative to the scene file's folder unless absolute."""
    path = Path(text)
    if not path.is_absolute() and source and not source.startswith("<"):
        path = Path(source).parent / path
    return path


def _refuse_2d_keys(t: Table, section: str) -> None:
    for key in TWO_D_ONLY.get(section, ()):
        if key in t.data:
            raise t.error(key, "is a 2D option; this scene's mesh is tetrahedral (3D)",
                          t.data[key])


def read_tet_mesh(t: Table) -> tuple[tetmesh.TetMesh, tuple[float, float, float]]:
    """The mesh of a 3D ``[mesh]`` table and its origin (lower corner) [m]."""
    _refuse_2d_keys(t, "mesh")
    if "path" in t.data:
        from .meshfile3d import read_tet_mesh_file

        path = mesh_file_path(t.string("path"), t.source)
        t.finish()
        mesh = read_tet_mesh_file(path, t.source, t.key("path"))
        return mesh, tuple(float(c) for c in mesh.vertices.min(axis=0))
    if "box" in t.data:
        size = t.numbers("box", 3, gt=0)
        cells = t.numbers("cells", 3, integer=True, ge=1)
        origin = t.numbers("origin", 3, [0.0, 0.0, 0.0])
        if int(np.prod(cells)) > tetmesh.MAX_TET_CELLS:
            raise t.error("cells", f"at most {tetmesh.MAX_TET_CELLS:,} cells", list(cells))
        t.finish()
        return tetmesh.box(*size, cells=tuple(cells), origin=tuple(origin)), tuple(origin)
    try:
        X = np.asarray(t.raw("vertices"), dtype=np.float64)
        T = np.asarray(t.raw("tets"), dtype=np.int64)
    except (TypeError, ValueError):
        raise SceneError("vertices must be [x, y, z] numbers and tets [i, j, k, l] indices",
                         t.source, t.key("vertices")) from None
    sides = t.table("sides") or Table({}, t.key("sides"), t.source)
    sets = {name: sides.raw(name) for name in sides.data}
    t.finish()
    try:
        mesh = tetmesh.build_tet_mesh(X, T)
    except ValueError as exc:
        raise SceneError(str(exc), t.source, t.key("tets")) from None
    faces = mesh.boundary_faces
    named = {}
    for name, v in sets.items():
        if name == "boundary" or not isinstance(v, list) or not all(
                isinstance(i, int) and not isinstance(i, bool) and 0 <= i < len(X) for i in v):
            raise sides.error(name, f"must be a list of vertex indices in [0, {len(X) - 1}] "
                              "('boundary' is reserved)", v)
        named[name] = faces[np.isin(faces, v).all(axis=1)]
    mesh = tetmesh.TetMesh(mesh.vertices, mesh.tets, {**mesh.sides, **named})
    return mesh, tuple(float(c) for c in X.min(axis=0))


def parse_scene3d(data: dict, source: str = "<scene>", default_name: str = "scene") -> Scene3D:
    """Validate a 3D scene given as a dict (as parsed from TOML)."""
    raw = copy.deepcopy(data)
    root = Table(data, "", source)
    _refuse_2d_keys(root, "")
    name = root.string("name", default_name)
    if not safe_name(name):
        raise root.error("name", f"may hold only letters, digits, '_', '.' and '-', may not "
                         f"start with '.' and has at most {MAX_NAME_LENGTH} characters", name)
    precision = root.choice("precision", tuple(PRECISIONS), "mixed")
    mesh, origin = read_tet_mesh(root.table("mesh", required=True))

    m = root.table("material", required=True)
    model = m.choice("model", MODELS, "stvk")
    plane = m.string("plane", "strain")
    if plane != "strain":
        raise m.error("plane", "is a 2D reduction; a 3D body uses the 3D law (leave it out)",
                      plane)
    material = material_class(model)(young=m.number("young", gt=0),
                                     poisson=m.number("poisson", gt=-1, lt=0.5),
                                     density=m.number("density", gt=0))
    m.finish()

    i = root.table("integrator") or Table({}, "integrator", source)
    _refuse_2d_keys(i, "integrator")
    method = i.string("method", "symplectic_euler")
    if method not in METHODS_3D:
        raise i.error("method", f"3D runs the explicit integrators {', '.join(METHODS_3D)} "
                      "(the implicit ones are 2D only)", method)
    safety = i.number("safety", 0.9, gt=0, le=1)
    energy_growth = i.number("energy_growth", 0.5, gt=0)
    i.finish()

    t = root.table("time", required=True)
    _refuse_2d_keys(t, "time")
    time, dt_auto = read_time(t, _read_time)  # "auto": resolved with the model (run3d.py)
    damping, _ = read_damping(root)
    gravity = read_gravity(root, 3)
    fixed, tractions = read_supports(root, mesh, 3, "face")
    init = root.table("initial") or Table({}, "initial", source)
    stretch = tuple(init.numbers("stretch", 3, [1.0, 1.0, 1.0], gt=0))
    velocity = tuple(init.numbers("velocity", 3, [0.0, 0.0, 0.0]))
    origin = tuple(init.numbers("origin", 3, list(origin)))
    init.finish()
    probes = _probes(root, mesh)
    root.finish()
    return Scene3D(name, source, precision, mesh, origin, material, time, method, safety,
                   energy_growth, gravity, damping, fixed, tractions, stretch,
                   velocity, probes[0][1], dt_auto, raw, tuple(probes[1:]))


def _probes(root, mesh) -> list[tuple[str, tuple[float, float, float]]]:
    """``[probe]`` or ``[[probe]]``: (name, point) of each, points inside the body, names of the
    second and later checked by ``scene.check_probe_name`` (default: the index); without any, the
    middle of the mesh's far x end."""
    from ..core.probes import nearest_vertex
    from .scene import check_probe_name

    single = isinstance(root.data.get("probe"), dict)
    tables = [root.table("probe")] if single else root.tables("probe")
    if not tables:
        lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
        return [("", (float(hi[0]), float(0.5 * (lo[1] + hi[1])), float(0.5 * (lo[2] + hi[2]))))]
    out, names = [], set()
    for i, p in enumerate(tables):
        point = tuple(p.numbers("point", 3))
        name = p.string("name", str(i)) if i else ""
        p.finish()
        if i:
            check_probe_name(p, name, names)
        if not tetmesh.contains(mesh.vertices, mesh.tets, point):
            near = mesh.vertices[nearest_vertex(mesh, point)]
            raise p.error("point", f"is outside the body: in none of its tets (its nearest "
                                   f"vertex is [{near[0]:.6g}, {near[1]:.6g}, {near[2]:.6g}])",
                          list(point))
        out.append((name, point))
    return out


def _read_time(t: Table) -> Time3D:
    """The ``Time3D`` of a 3D ``[time]`` table (``scene_sections.read_time``)."""
    usd_fps = t.number("usd_fps", gt=0) if "usd_fps" in t.data else None
    return Time3D(t.number("dt", gt=0), t.number("duration", gt=0),
                  t.integer("output_every", 10, ge=1), usd_fps)
