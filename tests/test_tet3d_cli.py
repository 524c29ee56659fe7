"""3D scenes: parsing, ``warp-fvm run`` to series.csv and a USD stage, and the exit-2 lines."""

import csv
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import ROOT, SCENES, one_error_line
from warp_fvm import load_scene
from warp_fvm.cli import main
from warp_fvm.io.scene import parse_scene
from warp_fvm.io.scene3d import Scene3D

HEADER = ("step,time,kinetic,elastic,gravity,external_work,total,min_det_f,probe_ux,probe_uy,"
          "probe_uz")


def _scene(**edits):
    data = {"name": "bar", "precision": "float64",
            "mesh": {"box": [1.0, 0.2, 0.2], "cells": [5, 1, 1]},
            "material": {"model": "stvk", "young": 1e6, "poisson": 0.3, "density": 1000.0},
            "time": {"dt": 1e-4, "duration": 1e-2, "output_every": 20},
            "fixed": [{"side": "left"}],
            "traction": [{"side": "right", "value": [0.0, -100.0, 0.0]}]}
    for key, value in edits.items():
        section, _, name = key.partition("__")
        if name:
            data.setdefault(section, {})[name] = value
        else:
            data[section] = value
    return data


def test_box_scene_parses_to_a_3d_scene():
    s = parse_scene(_scene())
    assert isinstance(s, Scene3D) and s.mesh.tet_count == 30 and s.tractions[0].value == (
        0.0, -100.0, 0.0)
    assert load_scene(SCENES / "cantilever_3d.toml").mesh.tet_count == 480


def test_cantilever_3d_runs_from_the_cli_to_series_and_usd(tmp_path, capsys):
    from pxr import Usd, UsdGeom

    out = tmp_path / "c3d"
    code = main(["run", "cantilever_3d", "--out", str(out), "--set", "time.duration=0.02",
                 "--set", "time.output_every=20"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "tets (3D" in printed and "steps/s" in printed
    with open(out / "series.csv") as f:
        rows = list(csv.reader(f))
    assert ",".join(rows[0]) == HEADER
    data = np.array(rows[1:], dtype=float)
    assert np.isfinite(data).all() and data[0, 0] == 0 and (np.diff(data[:, 0]) > 0).all()
    assert data[-1, 9] < 0.0  # the tip goes down
    kinetic, elastic, work = data[-1, 2], data[-1, 3], data[-1, 5]
    assert work > 0 and kinetic + elastic <= work * 1.001  # damped: no energy from nowhere
    scene = load_scene(SCENES / "cantilever_3d.toml")
    stage = Usd.Stage.Open(str(out / "cantilever_3d.usd"))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/cantilever_3d"))
    assert len(mesh.GetFaceVertexCountsAttr().Get()) == len(scene.mesh.boundary_faces)
    p0 = np.array(mesh.GetPointsAttr().Get(0))
    p_end = np.array(mesh.GetPointsAttr().Get(stage.GetEndTimeCode()))
    surface = np.unique(scene.mesh.boundary_faces)
    assert np.allclose(p0, scene.mesh.vertices[surface], atol=1e-6)
    assert p_end[:, 1].min() < p0[:, 1].min()  # bent down
    # The last sample equals the state of the last series row at the probe.
    probe = int(np.argmin(np.sum((scene.mesh.vertices[surface] - [1.0, 0.0, 0.0]) ** 2,
                                 axis=1)))
    assert np.allclose(p_end[probe] - p0[probe], data[-1, 8:11], atol=1e-6)
    assert (out / "energy.png").stat().st_size > 0 and "energy.png" in printed  # as in 2D


@pytest.mark.parametrize("edits,words", [
    (dict(mesh__diagonal="right"), 'mesh.diagonal = "right": is a 2D option'),
    (dict(scheme={"strain": "edge"}), "scheme = "),
    (dict(time__until_static=True), "time.until_static = true: is a 2D option"),
    (dict(material__plane="stress"), 'material.plane = "stress": is a 2D reduction'),
    (dict(integrator={"method": "implicit_euler"}), "implicit ones are 2D only"),
    (dict(gravity={"acceleration": [0.0, -9.81]}), "gravity.acceleration"),
    (dict(fixed=[{"side": "east"}]), "no such side"),
])
def test_2d_only_and_bad_options_exit_2(tmp_path, capfd, edits, words):
    import tomllib  # noqa: F401  (the scene is written as TOML below)

    path = tmp_path / "bar.toml"
    path.write_text(_toml(_scene(**edits)))
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    line = one_error_line(capfd)
    assert words in line and str(path) in line
    assert not (tmp_path / "o" / "series.csv").exists()


@pytest.mark.parametrize("flag", [["--deterministic"], ["--usd-thickness", "0.1"],
                                  ["--checkpoint-every", "2"], ["--assembly", "gather"]])
def test_2d_only_flags_exit_2(tmp_path, capfd, flag):
    assert main(["run", "cantilever_3d", "--out", str(tmp_path / "o"), *flag]) == 2
    assert "is a 2D option" in one_error_line(capfd)
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


@pytest.mark.parametrize("bad,words", [("inverted", "is inverted"),
                                       ("degenerate", "is degenerate"),
                                       ("unused vertex", "is used by no tet"),
                                       ("repeated", "repeats tet 0"),
                                       ("same side", "overlaps tet 0")])
def test_inconsistent_tets_exit_2(tmp_path, capfd, bad, words):
    X = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    X += {"degenerate": [[0.5, 0.0, 0.0]], "unused vertex": [[0.2, 0.2, 0.5]],
          "same side": [[0.2, 0.2, 0.5]]}.get(bad, [])
    T = {"inverted": [[0, 2, 1, 3]], "degenerate": [[0, 1, 2, 3], [0, 1, 4, 3]],
         "unused vertex": [[0, 1, 2, 3]],
         "repeated": [[0, 1, 2, 3], [0, 1, 2, 3]], "same side": [[0, 1, 2, 3], [0, 1, 2, 4]]}[bad]
    data = _scene(mesh={"vertices": X, "tets": T, "sides": {"base": [0, 1, 2]}},
                  fixed=[{"side": "base"}], traction=[])
    path = tmp_path / "tet.toml"
    path.write_text(_toml(data))
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    line = one_error_line(capfd)
    assert words in line and "mesh.tets" in line


def test_auto_step_with_every_vertex_fixed_exit_2(tmp_path, capfd):
    """As in 2D: no free vertex, no stable step to predict (it was a NaN warning and a vague
    'not a positive number')."""
    code = main(["run", "cantilever_3d", "--out", str(tmp_path / "o"), "--set",
                 'fixed.0.side="boundary"', "--set", "mesh.cells=[2,1,1]"])  # no inner vertex
    assert code == 2
    line = one_error_line(capfd)
    assert "time.dt" in line and "needs a free vertex" in line
    assert not (tmp_path / "o").exists()


def test_inline_tet_mesh_runs(tmp_path):
    X = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    data = _scene(mesh={"vertices": X, "tets": [[0, 1, 2, 3]], "sides": {"base": [0, 1, 2]}},
                  fixed=[{"side": "base"}], traction=[], initial={"velocity": [0, 0, 0.1]},
                  probe={"point": [0.0, 0.0, 1.0]})
    path = tmp_path / "tet.toml"
    path.write_text(_toml(data))
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--no-usd", "--quiet"]) == 0
    with open(tmp_path / "o" / "series.csv") as f:
        rows = list(csv.reader(f))
    assert float(rows[-1][10]) != 0.0  # the apex moved in z


def _toml(data: dict) -> str:
    """A minimal TOML writer for the scene dicts of these tests."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    lines, tables = [], []
    for k, v in data.items():
        if isinstance(v, dict):
            tables.append((k, v))
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            tables.extend((f"[{k}]", item) for item in v)
        elif not (isinstance(v, list) and not v):
            lines.append(f"{k} = {value(v)}")
    for name, table in tables:
        lines.append(f"[{name}]")
        sub = []
        for k, v in table.items():
            if isinstance(v, dict):
                sub.append((k, v))
            else:
                lines.append(f"{k} = {value(v)}")
        for k, v in sub:
            lines.append(f"[{name}.{k}]")
            lines.extend(f"{kk} = {value(vv)}" for kk, vv in v.items())
    return "\n".join(lines) + "\n"


def _write_msh(path, mesh, *, extra_triangle=None, empty_group=False):
    """The box ``mesh`` as a gmsh 2.2 file: tets (physical 'body'), the left faces ('clamp')
    and the right faces ('tip')."""
    import meshio

    left, right = mesh.sides["left"], mesh.sides["right"]
    if extra_triangle is not None:
        right = np.vstack([right, extra_triangle])
    cells = [("triangle", left), ("triangle", right), ("tetra", mesh.tets)]
    tags = [np.full(len(left), 1), np.full(len(right), 2), np.full(len(mesh.tets), 3)]
    field_data = {"clamp": np.array([1, 2]), "tip": np.array([2, 2]),
                  "body": np.array([3, 3])}
    if empty_group:
        field_data["lid"] = np.array([4, 2])
    meshio.write(path, meshio.Mesh(mesh.vertices, cells,
                                   cell_data={"gmsh:physical": tags, "gmsh:geometrical": tags},
                                   field_data=field_data), file_format="gmsh22", binary=False)


def _msh_scene(tmp_path, **write):
    from warp_fvm.core.tetmesh import box

    _write_msh(tmp_path / "bar.msh", box(1.0, 0.2, 0.2, cells=(5, 1, 1)), **write)
    data = _scene(mesh={"path": "bar.msh"}, fixed=[{"side": "clamp"}],
                  traction=[{"side": "tip", "value": [0.0, -100.0, 0.0]}])
    path = tmp_path / "bar.toml"
    path.write_text(_toml(data))
    return path


def test_gmsh_tet_mesh_with_physical_surfaces(tmp_path):
    path = _msh_scene(tmp_path)
    s = load_scene(path)
    ref = parse_scene(_scene())
    assert isinstance(s, Scene3D) and s.mesh.tet_count == ref.mesh.tet_count == 30
    assert len(s.mesh.sides["clamp"]) == len(ref.mesh.sides["left"]) == 2
    assert np.allclose(s.mesh.vertices[np.unique(s.mesh.sides["tip"])][:, 0], 1.0)
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--quiet", "--no-usd"]) == 0


@pytest.mark.parametrize("write,words", [
    (dict(extra_triangle=[[0, 1, 2]]), "mixing 2D and 3D elements"),
    (dict(empty_group=True), "surface group 'lid' names no faces"),
])
def test_bad_gmsh_tet_meshes_exit_2(tmp_path, capfd, write, words):
    from warp_fvm.core.tetmesh import box

    mesh = box(1.0, 0.2, 0.2, cells=(5, 1, 1))
    if "extra_triangle" in write:  # an interior face of the box: not a boundary face
        interior = [f for f in mesh.tets[:, [1, 2, 3]].tolist()
                    if sorted(f) not in np.sort(mesh.boundary_faces, axis=1).tolist()]
        write = dict(extra_triangle=[interior[0]])
    path = _msh_scene(tmp_path, **write)
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    line = one_error_line(capfd)
    assert words in line and "mesh.path" in line


def test_sweep_of_a_3d_scene_exits_2(tmp_path, capfd):
    assert main(["sweep", "cantilever_3d", "--out", str(tmp_path / "s"), "--set",
                 "material.young=[1e7,2e7]"]) == 2
    assert "sweeps are 2D only" in one_error_line(capfd)


def test_cantilever_3d_writes_a_paraview_series_that_matches_its_series(tmp_path):
    """``--vtk`` on a 3D scene: one VTU of tets per output frame at the series' times; the probe
    vertex's displacement is the series' probe u; Σ V_e Ψ_e is its elastic energy; σ is
    symmetric, det F > 0; ``--vtk-compress zlib`` holds the same arrays."""
    import meshio

    from warp_fvm.io.vtk import read_pvd

    runs = {}
    for compress in ("none", "zlib"):
        out = runs[compress] = tmp_path / compress
        assert main(["run", "cantilever_3d", "--out", str(out), "--no-usd", "--vtk",
                     "--vtk-compress", compress, "--set", "time.duration=0.02",
                     "--set", "time.output_every=20", "--quiet", "--no-plot"]) == 0
        assert not (out / "energy.png").exists()
    with open(runs["none"] / "series.csv") as f:
        series = np.array(list(csv.reader(f))[1:], dtype=float)
    frames = read_pvd(runs["none"] / "cantilever_3d.pvd")
    assert [t for t, _ in frames] == pytest.approx(series[:, 1].tolist(), rel=1e-12)
    last = meshio.read(runs["none"] / frames[-1][1])
    scene = load_scene(SCENES / "cantilever_3d.toml")
    assert last.cells[0].type == "tetra" and len(last.cells[0].data) == scene.mesh.tet_count
    X, tets = last.points, last.cells[0].data
    u, cell = last.point_data["displacement"], last.cell_data
    probe = np.argmin(np.sum((X - np.asarray(scene.probe)) ** 2, axis=1))
    assert u[probe] == pytest.approx(series[-1, 8:11], rel=1e-9, abs=1e-15)
    d = X[tets[:, 1:]] - X[tets[:, :1]]
    volume = np.linalg.det(d) / 6.0
    assert (volume > 0).all()
    assert np.dot(volume, cell["energy_density"][0]) == pytest.approx(series[-1, 3], rel=1e-9)
    sigma = cell["stress"][0].reshape(-1, 3, 3)
    # symmetric to the round-off of P Fᵀ in the scene's float32 compute precision (ε 1.2e-7)
    assert np.abs(sigma - sigma.transpose(0, 2, 1)).max() <= 1e-6 * np.abs(sigma).max()
    assert (cell["det_f"][0] > 0).all() and (cell["von_mises"][0] > 0).any()
    packed = meshio.read(runs["zlib"] / frames[-1][1])
    for name in ("energy_density", "stress", "von_mises", "det_f"):
        np.testing.assert_array_equal(packed.cell_data[name][0], cell[name][0])
    np.testing.assert_array_equal(packed.point_data["displacement"], u)


def test_ctrl_c_stops_a_3d_run_after_a_whole_frame_and_keeps_its_outputs(tmp_path):
    """SIGINT in a long 3D run: exit 130 with the interruption line and the summary; the series,
    the USD stage and the ParaView index hold the same frames (a frame is recorded whole before
    the run stops), every indexed file is on disk, and energy.png is drawn."""
    from pxr import Usd

    from warp_fvm.io.vtk import read_pvd

    out = tmp_path / "r"
    proc = subprocess.Popen(
        [sys.executable, "-m", "warp_fvm", "run", "cantilever_3d", "--out", str(out), "--vtk",
         "--set", "time.duration=1000", "--set", "time.output_every=20"],
        env=dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while proc.poll() is None and time.time() < deadline:
        if len(list(out.glob("vtk/frame_*.vtu"))) > 6:
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert stderr.strip().splitlines()[-1].startswith("interrupted (SIGINT) at step"), stderr
    assert "energy.png" in stdout and "vtk/" in stdout
    with open(out / "series.csv") as f:
        rows = len(f.read().strip().splitlines()) - 1
    frames = read_pvd(out / "cantilever_3d.pvd")
    assert len(frames) == rows > 6 and all((out / f).exists() for _, f in frames)
    stage = Usd.Stage.Open(str(out / "cantilever_3d.usd"))
    assert stage.GetEndTimeCode() - stage.GetStartTimeCode() + 1 == rows
    assert (out / "energy.png").exists()


@pytest.mark.parametrize("options, words", [(dict(vtk=True, vtk_compress="gzip"), "vtk_compress"),
                                            (dict(usd_color="stress"), "usd_color must be"),
                                            (dict(usd_thickness=0.1), "usd_thickness")])
def test_output_options_a_3d_run_cannot_honour_are_refused_before_any_file(tmp_path, options,
                                                                         words):
    from warp_fvm import OutputOptions, run_scene3d

    scene = load_scene(SCENES / "cantilever_3d.toml")
    with pytest.raises(ValueError, match=words):
        run_scene3d(scene, "cpu", tmp_path / "o", outputs=OutputOptions(**options))
    assert not (tmp_path / "o").exists()


def test_a_paraview_folder_that_cannot_be_made_is_exit_4_and_not_named_written(tmp_path, capfd):
    out = tmp_path / "o"
    out.mkdir()
    (out / "vtk").write_text("a file where the frames' folder goes")
    code = main(["run", "cantilever_3d", "--out", str(out), "--vtk", "--no-usd", "--no-plot",
                 "--set", "time.duration=0.01"])
    captured = capfd.readouterr()
    assert code == 4 and "error:" in captured.err
    summary = next(line for line in captured.out.splitlines() if "wrote" in line)
    assert ".pvd" not in summary and "vtk/" not in summary


@pytest.mark.parametrize("point", [[1.5, 0.1, 0.1], [0.5, 0.3, 0.1], [0.5, 0.1, -0.01]])
def test_a_probe_outside_the_body_is_exit_2_naming_it(tmp_path, capfd, point):
    """The bar is [0, 1] × [0, 0.2]²: a probe beyond its end or beside it is refused with the
    key and the point (as in 2D), not silently moved to the nearest vertex."""
    path = tmp_path / "bar.toml"
    path.write_text(_toml(_scene(probe={"point": point})))
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    line = one_error_line(capfd)
    assert "probe.point" in line and "outside the body" in line and str(path) in line
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_probes_on_the_boundary_and_inside_are_accepted():
    for point in ([1.0, 0.1, 0.1], [1.0, 0.0, 0.0], [0.37, 0.02, 0.15], [0.0, 0.2, 0.2]):
        assert parse_scene(_scene(probe={"point": point})).probe == tuple(point)


def test_several_probes_write_their_columns_from_their_nearest_vertices(tmp_path):
    """[[probe]] tables in 3D: the first writes probe_ux/uy/uz, a named one probe_<name>_u*;
    at the last frame each is the displacement of its nearest vertex in the ParaView series."""
    import meshio

    from warp_fvm.io.vtk import read_pvd

    probes = [{"point": [1.0, 0.1, 0.1]}, {"point": [0.5, 0.2, 0.0], "name": "mid"}]
    path = tmp_path / "bar.toml"
    path.write_text(_toml(_scene(probe=probes)))
    out = tmp_path / "o"
    assert main(["run", str(path), "--out", str(out), "--vtk", "--no-usd", "--no-plot",
                 "--quiet"]) == 0
    with open(out / "series.csv") as f:
        rows = list(csv.reader(f))
    assert ",".join(rows[0]) == HEADER + ",probe_mid_ux,probe_mid_uy,probe_mid_uz"
    last = np.array(rows[-1], dtype=float)
    vtu = meshio.read(out / read_pvd(out / "bar.pvd")[-1][1])
    for p, columns in zip(probes, (slice(8, 11), slice(11, 14))):
        v = np.argmin(np.sum((vtu.points - p["point"]) ** 2, axis=1))
        assert last[columns] == pytest.approx(vtu.point_data["displacement"][v], rel=1e-12)
    assert abs(last[12]) > 0  # the mid probe moves too


@pytest.mark.parametrize("second, words", [({"point": [0.5, 0.1, 0.1], "name": "a b"}, "name"),
                                           ({"point": [0.5, 0.5, 0.1]}, "outside the body")])
def test_a_bad_second_probe_is_exit_2(tmp_path, capfd, second, words):
    path = tmp_path / "bar.toml"
    path.write_text(_toml(_scene(probe=[{"point": [1.0, 0.1, 0.1]}, second])))
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    line = one_error_line(capfd)
    assert words in line and "probe" in line and str(path) in line


@pytest.mark.parametrize("field", ["von_mises", "det_f", "energy"])
def test_usd_color_paints_the_surface_with_the_field_of_the_tet_under_each_face(tmp_path, field):
    """``--usd-color FIELD`` on a 3D run: the stage's per-face field primvar holds, at the last
    frame, the values of the tets under the boundary faces (those of the ParaView series), and a
    displayColor for each face."""
    import meshio
    from pxr import Usd, UsdGeom

    from warp_fvm.io.usd_layout import COLOR_PRIMVARS
    from warp_fvm.io.vtk import read_pvd

    out = tmp_path / "o"
    assert main(["run", "cantilever_3d", "--out", str(out), "--vtk", "--usd-color", field,
                 "--no-plot", "--quiet", "--set", "time.duration=0.02"]) == 0
    stage = Usd.Stage.Open(str(out / "cantilever_3d.usd"))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/cantilever_3d"))
    end = stage.GetEndTimeCode()
    faces = len(mesh.GetFaceVertexCountsAttr().Get())
    api = UsdGeom.PrimvarsAPI(mesh)
    assert len(api.GetPrimvar("displayColor").Get(end)) == faces
    painted = np.asarray(api.GetPrimvar(COLOR_PRIMVARS[field]).Get(end), dtype=np.float32)
    vtu = meshio.read(out / read_pvd(out / "cantilever_3d.pvd")[-1][1])
    name = {"energy": "energy_density"}.get(field, field)
    tets = np.asarray(vtu.cell_data[name][0], dtype=np.float32)
    assert len(painted) == faces and np.isin(painted, tets).all() and np.ptp(painted) > 0


def test_a_3d_frame_evaluates_its_element_fields_once(tmp_path, monkeypatch):
    """Energies, the USD colours and the ParaView series of a frame share one ``element_fields``
    launch (it ran twice a frame: once for the energies, once for the outputs)."""
    from warp_fvm import OutputOptions, run_scene3d
    from warp_fvm.core.model3d import TetModel

    calls = []
    original = TetModel.element_fields
    monkeypatch.setattr(TetModel, "element_fields",
                        lambda self, x: calls.append(1) or original(self, x))
    scene = load_scene("cantilever_3d", ["time.duration=0.02", "time.output_every=10"])
    result = run_scene3d(scene, "cpu", tmp_path / "o",
                         outputs=OutputOptions(usd=False, vtk=True, plot=False))
    frames = len((tmp_path / "o" / "series.csv").read_text().splitlines()) - 1
    assert result.failure is None and frames >= 3 and len(list((tmp_path / "o").rglob("*.vtu")))
    assert len(calls) == frames
