"""Scene files: TOML → a validated, immutable ``Scene``.

A section that is absent switches its physics off: no ``[gravity]`` means no gravity, no
``[[fixed]]`` a free body, no ``[[traction]]`` no loads. Unknown keys are errors. See docs/scenes.md
for the schema.
"""

from __future__ import annotations

import copy
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core import mesh as meshlib
from ..core.builder import SCHEMES, TractionLoad
from ..core.materials import MODELS, PLANES, Material, material_class
from ..core.precision import PRECISIONS
from ..errors import SceneError
from ..solvers import EXPLICIT_METHODS, METHODS, STATIC_METHODS
from .layout import MAX_NAME_LENGTH, safe_name
from .ranges import check_ranges
from .safefile import MAX_SCENE_BYTES, read_regular
from .scene_mesh import read_mesh_table
from .scene_sections import read_damping, read_gravity, read_supports, read_time
from .schema import Table, apply_override

DEFAULT_PRECISION = "mixed"  # state in float64, element work in float32 (docs/precision.md)
BUILTIN_DIR = Path(__file__).resolve().parent.parent / "scenes"
DEFAULT_SCENE = "cantilever_gravity"
MAX_STEPS = 2**31 - 1  # the device clock counts steps in an int32
MAX_DEPTH = 32  # nesting of tables and arrays in a scene (the schema needs 5)


@dataclass(frozen=True)
class Time:
    dt: float | None  # step [s]; None until a "dt = auto" scene is resolved (scene_build.py)
    duration: float  # simulated time [s]
    output_every: int  # steps per output frame
    until_static: bool = False  # stop once at rest (dynamic relaxation); duration is the limit
    static_tolerance: float = 1e-5  # relative residual force and kinetic energy at rest
    usd_fps: float | None = None  # asked output frames per simulated second (sets output_every)

    @property
    def steps(self) -> int:
        """Number of steps: duration / dt rounded to the nearest integer (at least 1)."""
        if self.dt is None:
            raise ValueError("time.dt = 'auto' is not resolved yet (scene_build.resolve)")
        return max(1, int(round(self.duration / self.dt)))

    @property
    def frames_per_second(self) -> float:
        """Output frames per simulated second, 1 / (dt × output_every): the stage's rate."""
        if self.dt is None:
            raise ValueError("time.dt = 'auto' is not resolved yet (scene_build.resolve)")
        return 1.0 / (self.dt * self.output_every)


def stride_for_fps(dt: float, fps: float) -> int:
    """output_every giving the frame rate nearest ``fps`` [1/s] with step ``dt`` [s]: the
    nearest whole number of steps per frame, at least 1."""
    product = fps * dt
    if not product > 0 or 1.0 / product > MAX_STEPS:  # (underflow: no more than the steps)
        return MAX_STEPS
    return max(1, int(round(1.0 / product)))


LINEAR_SOLVERS = ("cg", "gmres")


@dataclass(frozen=True)
class Integrator:
    method: str = "symplectic_euler"  # time integrator
    safety: float = 0.9  # time.dt = "auto": dt = safety × predicted critical step
    energy_growth: float = 0.5  # failure when total − total(0) > this × max(kinetic + elastic)
    tolerance: float = 1e-8  # implicit: relative Newton residual
    max_newton: int = 25  # implicit: Newton iterations per step
    linear_solver: str = "cg"  # implicit: "cg" (GMRES fallback) or "gmres"
    max_linear: int = 1000  # implicit: Krylov iterations per Newton step
    preconditioner: str = "fsai"  # implicit: "fsai" or "jacobi"

    @property
    def explicit(self) -> bool:
        return self.method in EXPLICIT_METHODS


Traction = TractionLoad  # side, value [Pa], start, stop [s] (core/builder.py)


@dataclass(frozen=True)
class Scene:
    name: str
    source: str  # file the scene came from (for messages)
    precision: str
    mesh: meshlib.TriMesh
    origin: tuple[float, float]  # reference point of the initial stretch [m]
    material: Material  # a core material object (StVK, Linear, ...) with its parameters
    time: Time
    gravity: tuple[float, float] | None  # acceleration [m/s²]; None: off
    fixed: tuple[str, ...]  # side names whose vertices are fixed
    tractions: tuple[Traction, ...]
    stretch: tuple[float, float]  # initial x = origin + stretch (X − origin)
    velocity: tuple[float, float]  # initial velocity [m/s]
    probe: tuple[float, float]  # the first probe's material point [m] (columns probe_ux/uy)
    damping: float = 0.0  # mass-proportional damping c [1/s]; 0: off
    integrator: Integrator = Integrator()
    dt_auto: bool = False  # time.dt was "auto" (resolved from the critical step)
    scheme: str = "triangle"  # [scheme] strain: "triangle" (the seed's) or "edge" (smoothed)
    damping_auto: bool = False  # until_static without [damping]: c = 2 ω_1 (scene_build.py)
    raw: dict = field(repr=False, compare=False, default_factory=dict)
    probes: tuple[tuple[str, tuple[float, float]], ...] = ()  # every probe: (columns, point)

    @property
    def probe_points(self) -> list[tuple[str, tuple[float, float]]]:
        """(column prefix, material point [m]) of each probe: the first is ``probe``
        (probe_ux, probe_uy), the others ``probe_<name>``."""
        return list(self.probes) or [("probe", self.probe)]


def check_depth(data, source: str, limit: int = MAX_DEPTH) -> None:
    """SceneError when tables and arrays nest more than ``limit`` levels (without recursion,
    so any depth is refused cleanly)."""
    stack = [(data, 0, ())]
    while stack:
        node, depth, path = stack.pop()
        if depth > limit:
            raise SceneError(f"nests tables and arrays more than {limit} levels deep", source,
                             ".".join(map(str, path[:4])) + ("..." if len(path) > 4 else ""))
        if isinstance(node, dict):
            stack.extend((v, depth + 1, path + (k,)) for k, v in node.items())
        elif isinstance(node, list):
            stack.extend((v, depth + 1, path + (i,)) for i, v in enumerate(node))


def parse_scene(data: dict, source: str = "<scene>", default_name: str = "scene") -> Scene:
    """Validate a scene given as a dict (as parsed from TOML); a tetrahedral ``[mesh]`` gives
    a ``Scene3D`` (``scene3d.py``)."""
    check_depth(data, source)
    from .scene3d import is_3d

    if is_3d(data, source):
        from .scene3d import parse_scene3d

        return parse_scene3d(data, source, default_name)
    raw = copy.deepcopy(data)
    root = Table(data, "", source)
    name = root.string("name", default_name)
    if not safe_name(name):
        raise root.error("name", f"may hold only letters, digits, '_', '.' and '-', may not "
                         f"start with '.' and has at most {MAX_NAME_LENGTH} characters "
                         f"(it names the output files)", name)
    precision = root.choice("precision", tuple(PRECISIONS), DEFAULT_PRECISION)
    try:
        mesh, origin = read_mesh_table(root.table("mesh", required=True))
    except MemoryError:
        raise SceneError("the mesh does not fit in this machine's memory", source,
                         "mesh") from None
    except (ValueError, OverflowError) as exc:
        if isinstance(exc, SceneError):
            raise
        raise SceneError(str(exc), source, "mesh") from None

    m = root.table("material", required=True)
    material = material_class(m.choice("model", MODELS, "stvk"))(
        young=m.number("young", gt=0),
        poisson=m.number("poisson", gt=-1, lt=0.5),
        density=m.number("density", gt=0),
        plane=m.choice("plane", PLANES, "strain"),
    )
    m.finish()

    i = root.table("integrator") or Table({}, "integrator", source)
    integrator = Integrator(
        method=i.choice("method", METHODS, "symplectic_euler"),
        safety=i.number("safety", 0.9, gt=0, le=1),
        energy_growth=i.number("energy_growth", 0.5, gt=0),
        tolerance=i.number("tolerance", 1e-8, gt=0, lt=1),
        max_newton=i.integer("max_newton", 25, ge=1),
        linear_solver=i.choice("linear_solver", LINEAR_SOLVERS, "cg"),
        max_linear=i.integer("max_linear", 1000, ge=1),
        preconditioner=i.choice("preconditioner", ("fsai", "jacobi"), "fsai"))
    i.finish()

    t = root.table("time", required=True)
    if t.raw("dt") == "auto" and not integrator.explicit:
        raise t.error("dt", f"'auto' picks an explicit step; give a number for "
                      f"{integrator.method}", "auto")
    time, dt_auto = read_time(t, _read_time)  # "auto": resolved with the model (scene_build.py)

    sc = root.table("scheme") or Table({}, "scheme", source)
    scheme = sc.choice("strain", SCHEMES, "triangle")
    sc.finish()

    damping, d = read_damping(root)
    static = integrator.method in STATIC_METHODS
    if static and not time.until_static:
        raise i.error("method", "is a static solver: it needs time.until_static = true",
                      integrator.method)
    if static and d is not None:
        raise i.error("method", "is a static solver and uses no [damping]: remove it",
                      integrator.method)
    # chosen from the lowest frequency
    damping_auto = time.until_static and d is None and not static
    if time.until_static and d is not None and damping == 0.0:
        raise t.error("until_static", "needs damping: an undamped body never comes to rest "
                      "(leave out [damping] to have it chosen)", True)

    gravity = read_gravity(root, 2)
    fixed, tractions = read_supports(root, mesh, 2, "edge")

    init = root.table("initial") or Table({}, "initial", source)
    stretch = init.numbers("stretch", 2, [1.0, 1.0], gt=0)
    velocity = init.numbers("velocity", 2, [0.0, 0.0])
    origin = init.numbers("origin", 2, list(origin))
    init.finish()

    probes = _probes(root, mesh)
    root.finish()
    scene = Scene(name, source, precision, mesh, origin, material, time, gravity, fixed,
                  tractions, stretch, velocity, probes[0][1], damping, integrator,
                  dt_auto, scheme=scheme, damping_auto=damping_auto, raw=raw,
                  probes=tuple(probes))
    check_ranges(scene)
    return scene


def _read_time(t: Table) -> Time:
    """The ``Time`` of a 2D ``[time]`` table (``scene_sections.read_time``)."""
    usd_fps = t.number("usd_fps", gt=0) if "usd_fps" in t.data else None
    return Time(t.number("dt", gt=0), t.number("duration", gt=0),
                t.integer("output_every", 10, ge=1), t.boolean("until_static", False),
                t.number("static_tolerance", 1e-5, gt=0, lt=1), usd_fps)


def check_probe_name(table: Table, name: str, names: set) -> None:
    """SceneError unless ``name`` (of a second or later probe) is letters, digits or '_' and not
    in ``names`` (the names so far, which it joins)."""
    if not re.fullmatch(r"[A-Za-z0-9_]+", name) or name in names:
        raise table.error("name", "must be letters, digits or '_', unique among the probes", name)
    names.add(name)


def _probes(root: Table, mesh: meshlib.TriMesh) -> list[tuple[str, tuple[float, float]]]:
    """``[probe]`` or ``[[probe]]``: (column prefix, point) of each; the first is ``probe``,
    the others ``probe_<name>`` (name default: the index). A point outside the body is an
    error; without any, the middle of the mesh's right end (snapped onto the body)."""
    from ..core.probes import probe_at

    single = isinstance(root.data.get("probe"), dict)  # [probe]: keys named probe.point
    tables = [root.table("probe")] if single else root.tables("probe")
    if not tables:
        lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
        probe = probe_at(mesh, (float(hi[0]), float(0.5 * (lo[1] + hi[1]))))
        X = mesh.vertices[list(probe.vertices)]
        point = np.asarray(probe.weights) @ X
        return [("probe", (float(point[0]), float(point[1])))]
    out, names = [], set()
    for i, p in enumerate(tables):
        point = p.numbers("point", 2)
        name = p.string("name", str(i)) if i else None
        p.finish()
        if name is not None:
            check_probe_name(p, name, names)
        try:
            probe_at(mesh, point, outside="error")
        except ValueError as exc:
            raise p.error("point", str(exc), list(point)) from None
        out.append(("probe" if i == 0 else f"probe_{name}", point))
    return out


def check_steps(time: Time, source: str) -> None:
    """SceneError unless ``time.duration`` holds between one and ``MAX_STEPS`` steps of dt."""
    if time.duration < time.dt:
        raise SceneError(f"is shorter than one step (dt = {time.dt})", source, "time.duration",
                         time.duration)
    if time.duration / time.dt > MAX_STEPS:
        raise SceneError(f"needs more than {MAX_STEPS:,} steps of dt = {time.dt}", source,
                         "time.duration", time.duration)


def resolve_scene_path(spec: str | Path) -> Path:
    """A scene file path, or the name of a built-in scene (``cantilever_gravity``)."""
    path = Path(spec)
    if path.exists() or path.suffix:
        return path
    builtin = BUILTIN_DIR / f"{spec}.toml"
    return builtin if builtin.exists() else path


def builtin_scenes() -> list[str]:
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))


def scene_description(path: str | Path) -> str:
    """The first sentence of a scene file's leading comment (its ``#`` lines before any key),
    on one line; "" without one."""
    words = []
    text = read_regular(path, MAX_SCENE_BYTES, what="scene file").decode("utf-8", "replace")
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        words += line.lstrip("#").split()
    text = " ".join(words)
    end = re.search(r"[.!?](?=\s+[A-Z]|$)", text)  # not "Fig. 13"
    return text[: end.start() + 1] if end else text


def load_scene(path: str | Path, overrides=(), *, usd_fps: float | None = None) -> Scene:
    """Read, override (``KEY=VALUE`` strings) and validate a scene file. ``usd_fps`` [1/s]
    (``--usd-fps``) sets ``time.usd_fps`` in place of the file's ``time.output_every``."""
    path = resolve_scene_path(path)
    source = str(path)
    if not path.exists() and not path.is_symlink():
        raise SceneError(f"no such scene file (built-in scenes: {', '.join(builtin_scenes())})",
                         source)
    data = read_regular(path, MAX_SCENE_BYTES, what="scene file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError(f"cannot read scene file: not UTF-8 text ({exc.reason} at byte "
                         f"{exc.start})", source) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"invalid TOML: {exc}", source) from None
    except RecursionError:
        raise SceneError(f"invalid scene: tables and arrays nest more than {MAX_DEPTH} levels "
                         f"deep", source) from None
    for assignment in overrides:
        apply_override(data, assignment)
    if usd_fps is not None:
        time = data.get("time")
        if isinstance(time, dict):
            time.pop("output_every", None)
            time["usd_fps"] = usd_fps
    return parse_scene(data, source, default_name=path.stem)
