"""Property-based tests: any scene or mesh input gives a valid result or a clean SceneError."""

import copy

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import beam
from warp_fvm import SceneError, parse_scene
from warp_fvm.core.mesh import build_mesh

scalars = st.one_of(st.none(), st.booleans(), st.integers(-10, 1000), st.integers(),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.text(max_size=6), inner,
                                                                       max_size=3)),
                      max_leaves=8)
BASE = beam(traction=[{"side": "right", "value": [0.0, -1.0], "stop": 0.5}],
            gravity={"acceleration": [0.0, -9.81]}, initial={"stretch": [1.0, 1.0]},
            probe={"point": [3.0, 0.0]})
PATHS = [(section, key) for section, table in BASE.items() if isinstance(table, dict)
         for key in table] + [(s, None) for s in BASE] + [("fixed", 0), ("traction", 0)]


def _check(data):
    try:
        scene = parse_scene(data, "fuzz.toml")
    except SceneError as err:
        message = str(err)
        assert message.startswith("fuzz.toml") and "\n" not in message
        return None
    assert scene.mesh.triangle_count >= 1 and scene.time.steps >= 1
    if scene.mesh.triangle_count <= 2000:  # a valid scene builds and steps
        from warp_fvm import Simulation

        sim = Simulation(scene, "cpu")
        sim.step(2)
        frame = sim.diagnostics()
        assert frame.step == 2
    return scene


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(edits=st.lists(st.tuples(st.sampled_from(PATHS), values), min_size=1, max_size=3))
def test_scene_loader_never_crashes(edits):
    data = copy.deepcopy(BASE)
    for (section, key), value in edits:
        if key is None:
            data[section] = value
        elif isinstance(data.get(section), dict):
            data[section][key] = value
        elif isinstance(data.get(section), list) and isinstance(key, int) and data[section]:
            data[section][key] = value
    _check(data)


@settings(max_examples=200, deadline=None)
@given(extra=st.dictionaries(st.text(min_size=1, max_size=10), values, min_size=1, max_size=3))
def test_unknown_top_level_keys_are_rejected(extra):
    data = copy.deepcopy(BASE)
    known = set(data) | {"precision", "initial", "probe", "gravity", "fixed", "traction", "name",
                         "damping", "integrator"}
    extra = {k: v for k, v in extra.items() if k not in known}
    data.update(extra)
    if extra:
        try:
            parse_scene(data, "fuzz.toml")
        except SceneError as err:
            assert "unknown key" in str(err) or "required" in str(err)
        else:
            raise AssertionError("unknown key accepted")


coords = st.floats(-10, 10, allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(vertices=st.lists(st.tuples(st.one_of(coords, st.just(float("nan"))), coords),
                         min_size=0, max_size=8),
       triangles=st.lists(st.tuples(st.integers(-2, 9), st.integers(-2, 9), st.integers(-2, 9)),
                          min_size=0, max_size=8))
def test_mesh_validation_never_crashes(vertices, triangles):
    try:
        mesh = build_mesh(np.array(vertices, dtype=float).reshape(-1, 2),
                          np.array(triangles, dtype=np.int64).reshape(-1, 3), source="m.toml")
    except SceneError as err:
        assert str(err).startswith("m.toml: mesh") and "\n" not in str(err)
    else:
        from warp_fvm.core.mesh import signed_areas

        assert (signed_areas(mesh.vertices, mesh.triangles) > 0).all()
        assert np.isfinite(mesh.vertices).all()
        assert set(np.unique(mesh.triangles)) == set(range(mesh.vertex_count))


@settings(max_examples=150, deadline=None)
@given(nx=st.integers(1, 6), ny=st.integers(1, 6), seed=st.integers(0, 1000),
       jitter=st.floats(0.0, 0.24))
def test_perturbed_valid_meshes_pass_and_validate(nx, ny, seed, jitter):
    """Interior jitter below a quarter of a cell in each coordinate keeps a rectangle valid
    (a unit right triangle's area ½ stays positive for moves up to 0.25; at 0.3 it can fold,
    which the mesh check rightly refuses); the geometry then holds."""
    from warp_fvm.core.geometry import dual_geometry
    from warp_fvm.core.mesh import rectangle

    m = rectangle(float(nx), float(ny), cells=(nx, ny), diagonal="alternate")
    X = m.vertices.copy()
    inner = np.setdiff1d(np.arange(m.vertex_count), m.side_vertices("boundary"))
    X[inner] += np.random.default_rng(seed).uniform(-jitter, jitter, (len(inner), 2))
    g = dual_geometry(build_mesh(X, m.triangles))
    assert abs(g.dual_area.sum() - nx * ny) < 1e-9 * nx * ny
