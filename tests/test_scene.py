"""Scene loading: the documented schema, defaults, overrides and one-line errors."""

import copy

import pytest

from conftest import SCENES, beam
from warp_fvm import SceneError, load_scene, parse_scene
from warp_fvm.io.schema import apply_override, parse_toml_value

ISSUE_SCHEMA = '''
name = "cantilever_gravity"
[mesh]
shape = "rectangle"
length = 4.0
height = 2.0
origin = [0.0, -1.0]
cells = [14, 4]
diagonal = "right"
[material]
model = "stvk"
young = 1.0e5
poisson = 0.3
density = 100.0
plane = "strain"
[time]
dt = 1.0e-3
duration = 1.0
output_every = 10
[gravity]
acceleration = [0.0, -9.81]
[[fixed]]
side = "left"
[[traction]]
side = "right"
value = [0.0, -1000.0]
start = 0.0
stop = 0.2
[initial]
stretch = [1.0, 1.0]
velocity = [0.0, 0.0]
[probe]
point = [4.0, 0.0]
'''


def test_documented_schema_loads(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(ISSUE_SCHEMA)
    s = load_scene(path)
    assert s.name == "cantilever_gravity" and s.precision == "mixed"  # the default
    assert s.mesh.triangle_count == 14 * 4 * 2
    assert s.gravity == (0.0, -9.81) and s.fixed == ("left",)
    assert s.tractions[0].stop == 0.2 and s.time.steps == 1000
    assert s.probe == (4.0, 0.0)


def test_absent_sections_switch_physics_off():
    s = parse_scene(beam(fixed=None))
    assert s.gravity is None and s.fixed == () and s.tractions == ()
    assert s.stretch == (1.0, 1.0) and s.velocity == (0.0, 0.0)


@pytest.mark.parametrize("name", sorted(p.stem for p in SCENES.glob("*.toml")))
def test_shipped_scenes_load(name):
    s = load_scene(SCENES / f"{name}.toml")
    assert s.name == name


def test_builtin_name_resolves():
    assert load_scene("cantilever_gravity").name == "cantilever_gravity"


def test_overrides():
    s = load_scene(SCENES / "cantilever_traction.toml",
                   ["material.young=1.5e5", "mesh.cells=[28,8]", "time.dt=5e-4",
                    "traction.0.stop=0.3", "material.plane=stress", "gravity.acceleration=[0,-1]"])
    assert s.material.young == 1.5e5 and s.mesh.triangle_count == 28 * 8 * 2
    assert s.time.dt == 5e-4 and s.tractions[0].stop == 0.3 and s.material.plane == "stress"
    assert s.gravity == (0.0, -1.0)


def test_parse_toml_value():
    assert parse_toml_value("1e5") == 1e5 and parse_toml_value("[1, 2]") == [1, 2]
    assert parse_toml_value('"a b"') == "a b" and parse_toml_value("strain") == "strain"


@pytest.mark.parametrize("assignment, words", [
    ("material.young", "KEY=VALUE"), ("=3", "KEY=VALUE"), ("a..b=1", "KEY=VALUE"),
    ("traction.5.stop=1", "no entry 5"), ("material.young.x=1", "not a table"),
])
def test_bad_overrides(assignment, words):
    data = beam(traction=[{"side": "right", "value": [0, 1]}])
    with pytest.raises(SceneError, match=words):
        apply_override(copy.deepcopy(data), assignment)


BAD = [
    # (edit of the beam dict, words expected in the message, key named)
    (dict(material__young=-1.0), "must be > 0", "material.young = -1.0"),
    (dict(material__young=0), "must be > 0", "material.young = 0"),
    (dict(material__young="stiff"), "finite number", "material.young"),
    (dict(material__poisson=0.5), "must be < 0.5", "material.poisson = 0.5"),
    (dict(material__poisson=-1.0), "must be > -1", "material.poisson"),
    (dict(material__density=0.0), "must be > 0", "material.density"),
    (dict(material__model="rubber"), "must be one of", "material.model"),
    (dict(material__plane="flat"), "must be one of", "material.plane"),
    (dict(material__yung=1.0), "did you mean 'young'", "material.yung"),
    (dict(time__dt=0.0), "must be > 0", "time.dt = 0.0"),
    (dict(time__dt=-1e-3), "must be > 0", "time.dt"),
    (dict(time__duration=0.0), "must be > 0", "time.duration"),
    (dict(time__duration=1e-4), "shorter than one step", "time.duration"),
    (dict(time__output_every=0), "must be >= 1", "time.output_every"),
    (dict(time__output_every=2.5), "integer", "time.output_every"),
    (dict(mesh__cells=[0, 4]), ">= 1", "mesh.cells"),
    (dict(mesh__cells=[4]), "list of 2", "mesh.cells"),
    (dict(mesh__length=-2.0), "must be > 0", "mesh.length"),
    (dict(mesh__diagonal="up"), "must be one of", "mesh.diagonal"),
    (dict(mesh__shape="circle"), "must be one of", "mesh.shape"),
    (dict(fixed=[{"side": "west"}]), "no such side", "fixed.0.side = \"west\""),
    (dict(fixed=[{"sid": "left"}]), "did you mean 'side'", "fixed.0.sid"),
    (dict(traction=[{"side": "right", "value": [1.0]}]), "list of 2", "traction.0.value"),
    (dict(traction=[{"side": "right", "value": [1, 0], "start": 0.2, "stop": 0.1}]),
     "must be > 0.2", "traction.0.stop"),
    (dict(traction=[{"value": [1, 0]}]), "missing", "traction.0.side"),
    (dict(initial={"stretch": [0.0, 1.0]}), "must be > 0", "initial.stretch"),
    (dict(gravity={"acceleration": [0.0, float("nan")]}), "list of 2 finite", "gravity"),
    (dict(precision="float16"), "must be one of", "precision"),
    (dict(name="a b"), "letters, digits", "name"),
    (dict(materials={}), "did you mean 'material'", "materials"),
    (dict(material=None), "missing", "material"),
    (dict(mesh={"shape": "triangles", "vertices": [[0, 0], [1, 0], [0, 1]],
                "triangles": [[0, 2, 1]]}), "clockwise", "mesh.triangles"),
    (dict(mesh={"shape": "triangles", "vertices": [[0, 0], [1, 0], [0, 1], [1, 1]],
                "triangles": [[0, 1, 2]], "sides": {"left": [0, 2]}}), "not used", "mesh.vertices"),
    (dict(mesh={"shape": "triangles", "vertices": [[0, 0], [1, 0], [0, 1]],
                "triangles": [[0, 1, 2]], "sides": {"left": [0, 7]}}), "indices", "mesh.sides.left"),
]


@pytest.mark.parametrize("edit, words, key", BAD, ids=[b[2] for b in BAD])
def test_bad_scene_values(edit, words, key):
    with pytest.raises(SceneError) as err:
        parse_scene(beam(**edit), source="bad.toml")
    message = str(err.value)
    assert words in message and key in message, message
    assert message.startswith("bad.toml: ") and "\n" not in message


def test_custom_triangle_mesh_with_sides():
    s = parse_scene(beam(mesh={"shape": "triangles",
                               "vertices": [[0, 0], [1, 0], [1, 1], [0, 1]],
                               "triangles": [[0, 1, 2], [0, 2, 3]],
                               "sides": {"left": [0, 3], "right": [1, 2]}}))
    assert s.mesh.sides["left"].tolist() == [[3, 0]] and s.fixed == ("left",)


def test_damping_and_until_static_keys():
    s = parse_scene(beam(damping={"mass": 2.0}, time={"dt": 1e-3, "duration": 1.0,
                                                      "until_static": True}))
    assert s.damping == 2.0 and s.time.until_static and s.time.static_tolerance == 1e-5
    # Without [damping] the damping is chosen from the lowest frequency (issue: static answers
    # without tuning); an explicit zero is refused.
    assert parse_scene(beam(time={"dt": 1e-3, "duration": 1.0, "until_static": True})).damping_auto
    with pytest.raises(SceneError, match="needs damping"):
        parse_scene(beam(damping={"mass": 0.0}, time={"dt": 1e-3, "duration": 1.0,
                                                      "until_static": True}))
    with pytest.raises(SceneError, match="damping.mass = -1.0: must be >= 0"):
        parse_scene(beam(damping={"mass": -1.0}))
    with pytest.raises(SceneError, match="time.until_static = 1: must be true or false"):
        parse_scene(beam(damping={"mass": 1.0}, time={"dt": 1e-3, "duration": 1.0,
                                                      "until_static": 1}))
