"""Probes anywhere: barycentric interpolation inside a triangle, exact vertices, edges, several
probes with their own series columns, and a point outside the body refused with exit 2."""

import csv

import numpy as np
import pytest

from conftest import beam
from warp_fvm import SceneError, Simulation, parse_scene, run_scene, OutputOptions
from warp_fvm.cli import main
from warp_fvm.core.mesh import build_mesh, rectangle
from warp_fvm.core.probes import probe_at


def _rows(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


def test_probe_weights_are_barycentric():
    mesh = rectangle(3.0, 1.5, cells=(6, 2), origin=(0.0, -0.75))
    X = mesh.vertices
    p = probe_at(mesh, (1.3, 0.1))
    assert len(p.vertices) == 3 and sum(p.weights) == pytest.approx(1.0, abs=1e-15)
    assert min(p.weights) > 0
    np.testing.assert_allclose(np.asarray(p.weights) @ X[list(p.vertices)], [1.3, 0.1],
                               rtol=0, atol=1e-14)
    vertex = probe_at(mesh, X[7])
    assert vertex.vertices == (7,) and vertex.weights == (1.0,)
    edge = probe_at(mesh, 0.25 * X[0] + 0.75 * X[1])  # on the bottom boundary edge
    assert sorted(edge.vertices) == [0, 1] and sorted(edge.weights) == pytest.approx([0.25, 0.75])
    inner = probe_at(mesh, 0.5 * (X[1] + X[8]))  # on an interior edge
    assert sorted(inner.vertices) == [1, 8] and inner.weights == pytest.approx((0.5, 0.5))
    with pytest.raises(ValueError, match="outside the body, 1 m from its nearest boundary point "
                                         r"\[3, 0.75\]"):
        probe_at(mesh, (3.0, 1.75), outside="error")
    snapped = probe_at(mesh, (4.0, 0.0))  # the default: the nearest boundary point
    assert snapped.vertices == (nearest := int(np.argmin(np.sum((X - [3, 0]) ** 2, 1))),)
    assert snapped.weights == (1.0,) and nearest >= 0


def test_probe_inside_a_triangle_interpolates_a_linear_field(cpu):
    """x(0) = stretch (X − origin) + origin is linear: the probe reads it exactly anywhere."""
    scene = parse_scene(beam(initial={"stretch": [1.1, 0.95]},
                             probe=[{"point": [1.3, 0.1]}, {"point": [2.9, -0.6], "name": "tip"}]))
    sim = Simulation(scene, cpu)
    frame = sim.diagnostics()
    origin = np.asarray(scene.origin)
    for (ux, uy), point in zip([(frame.probe_ux, frame.probe_uy), frame.probes],
                               ([1.3, 0.1], [2.9, -0.6])):
        expected = (np.array([1.1, 0.95]) - 1.0) * (np.asarray(point) - origin)
        np.testing.assert_allclose([ux, uy], expected, rtol=1e-12, atol=1e-15)


def test_several_probes_have_their_own_columns(tmp_path, cpu):
    data = beam(gravity={"acceleration": [0.0, -9.81]},
                time={"dt": 1e-3, "duration": 0.03, "output_every": 10})
    run_scene(parse_scene(dict(data, probe={"point": [3.0, 0.0]})), cpu, tmp_path / "one",
              outputs=OutputOptions(usd=False, plot=False))
    many = dict(data, probe=[{"point": [3.0, 0.0]}, {"point": [1.7, 0.2]},
                             {"point": [3.0, 0.75], "name": "corner"}])
    run_scene(parse_scene(many), cpu, tmp_path / "many", outputs=OutputOptions(usd=False,
                                                                              plot=False))
    header_one, one = _rows(tmp_path / "one" / "series.csv")
    header, rows = _rows(tmp_path / "many" / "series.csv")
    assert header == header_one + ["probe_1_ux", "probe_1_uy", "probe_corner_ux",
                                   "probe_corner_uy"]
    np.testing.assert_array_equal(rows[:, :len(header_one)], one)  # the first keeps its columns
    assert np.abs(rows[-1, len(header_one):]).min() > 0  # the others move
    sim = Simulation(parse_scene(many), cpu)  # their values: the P1 interpolation of the state
    sim.step(30)
    u = sim.positions() - sim.model.rest
    mesh = sim.scene.mesh
    for name, point in (("probe_1", (1.7, 0.2)), ("probe_corner", (3.0, 0.75))):
        p = probe_at(mesh, point)
        expected = np.asarray(p.weights) @ u[list(p.vertices)]
        got = rows[-1, [header.index(f"{name}_ux"), header.index(f"{name}_uy")]]
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-18)


def test_sweep_variants_keep_every_probe(tmp_path):
    assert main(["sweep", "cantilever_traction", "--out", str(tmp_path), "--no-usd", "--quiet",
                 "--set", "time.duration=0.02", "--set", "material.young=[1e5,2e5]",
                 "--set", "probe=[{point=[3.0,0.0]},{point=[1.5,0.1],name=\"mid\"}]"]) == 0
    for i in range(2):
        header, rows = _rows(tmp_path / f"cantilever_traction_{i}" / "series.csv")
        assert header[-2:] == ["probe_mid_ux", "probe_mid_uy"] and len(rows) == 3


@pytest.mark.parametrize("probe, message", [
    ({"point": [3.5, 0.0]}, "probe.point = [3.5, 0.0]: is outside the body, 0.5 m from"),
    ([{"point": [1.0, 0.0]}, {"point": [1.0, 2.0]}], "probe.1.point = [1.0, 2.0]: is outside"),
    ([{"point": [1.0, 0.0]}, {"point": [1.0, 0.1], "name": "a b"}], "probe.1.name = \"a b\""),
    ([{"point": [1.0, 0.0]}, {"point": [1.0, 0.1], "name": "x"},
      {"point": [1.0, 0.2], "name": "x"}], "unique among the probes"),
])
def test_bad_probes_name_key_and_value(probe, message):
    with pytest.raises(SceneError) as err:
        parse_scene(beam(probe=probe), "s.toml")
    assert message in str(err.value) and str(err.value).startswith("s.toml: ")


def test_default_probe_of_a_tapered_body_snaps_onto_it(cpu):
    """No [probe]: the middle of the bounding box's right end, (2, 0.5), lies outside this
    tapered panel (its right end spans y = 0.6 .. 1); the probe is the nearest boundary point,
    on the lower edge from (0, 0) to (2, 0.6)."""
    from warp_fvm.core.probes import nearest_boundary_point

    vertices, triangles = [[0, 0], [2, 0.6], [2, 1], [0, 1]], [[0, 1, 2], [0, 2, 3]]
    scene = parse_scene({"name": "taper", "mesh": {"shape": "triangles", "vertices": vertices,
                                                   "triangles": triangles},
                         "material": {"young": 1e5, "poisson": 0.3, "density": 100.0},
                         "time": {"dt": 1e-3, "duration": 0.01}})
    mesh = scene.mesh
    a, b, s, dist = nearest_boundary_point(mesh, (2.0, 0.5))
    assert sorted([a, b]) == [0, 1] and 0 < s < 1 and dist < 0.1
    np.testing.assert_allclose(np.hypot(scene.probe[0] - 2.0, scene.probe[1] - 0.5), dist,
                               rtol=1e-12)
    probe_at(mesh, scene.probe, outside="error")  # on the body
    sim = Simulation(scene, cpu)
    assert sorted(sim.probes[0].vertices) == [0, 1]
