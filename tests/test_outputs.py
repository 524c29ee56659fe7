"""Outputs people use: energy.png, frame pictures and animations, the VTU series, the USD slab,
colours and USD's own compliance check, and the exit codes of bad render input."""

import importlib
import sys

import numpy as np
import pytest

from conftest import beam
from warp_fvm import OutputOptions, RunControl, Simulation, parse_scene, run_scene
from warp_fvm.cli import main
from warp_fvm.core.fields import eval_fields, nodal_forces
from warp_fvm.core.mesh import signed_areas
from warp_fvm.io.plots import write_energy_plot

def _installed(*modules):
    try:
        return all(importlib.import_module(m) for m in modules)
    except ImportError:
        return False


charts = pytest.mark.skipif(not _installed("matplotlib", "imageio"),
                            reason="pictures need the charts extra (matplotlib, imageio)")


def _scene(duration=0.05, **over):
    """The small test beam with gravity and an end traction released at 0.02 s."""
    return parse_scene(beam(gravity={"acceleration": [0.0, -9.81]},
                            traction=[{"side": "right", "value": [0.0, -800.0], "stop": 0.02}],
                            time={"dt": 1e-3, "duration": duration, "output_every": 10}, **over))


def _image(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))


def _nontrivial(img):
    """A picture, not a blank: many colours, a white background that is not everything, and
    some saturated (coloured) pixels."""
    colours = len(np.unique(img.reshape(-1, 3), axis=0))
    white = (img > 240).all(axis=2).mean()
    spread = img.max(axis=2).astype(int) - img.min(axis=2)
    return colours > 500 and 0.3 < white < 0.98 and (spread > 80).mean() > 0.005


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "beam"
    result = run_scene(_scene(), "cpu", out, outputs=OutputOptions(vtk=True, usd_color="von_mises"))
    assert result.failure is None
    return out


# -- energy.png -----------------------------------------------------------------------------------
@charts
def test_energy_png_written_and_skipped(tmp_path, run_dir, capsys, monkeypatch):
    img = _image(run_dir / "energy.png")
    assert img.shape == (600, 800, 3) and _nontrivial(img)
    assert main(["run", "free_compressed", "--out", str(tmp_path / "a"),
                 "--set", "time.duration=0.02"]) == 0
    assert (tmp_path / "a" / "energy.png").exists()
    assert "energy.png" in capsys.readouterr().out
    assert main(["run", "free_compressed", "--out", str(tmp_path / "b"),
                 "--set", "time.duration=0.02", "--no-plot"]) == 0
    assert not (tmp_path / "b" / "energy.png").exists()
    run_scene(_scene(0.01), "cpu", tmp_path / "c", outputs=OutputOptions(plot=False))
    assert not (tmp_path / "c" / "energy.png").exists()
    (tmp_path / "c" / "series.csv").write_text("step,time\n")  # no rows: nothing to draw
    assert write_energy_plot(tmp_path / "c") is None
    # Without matplotlib: the run succeeds, energy.png is skipped with a warning.
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    capsys.readouterr()
    assert main(["run", "free_compressed", "--out", str(tmp_path / "d"),
                 "--set", "time.duration=0.02"]) == 0
    assert not (tmp_path / "d" / "energy.png").exists()
    assert "warning: energy.png skipped: matplotlib is not installed" in capsys.readouterr().err


# -- frame pictures -------------------------------------------------------------------------------
@charts
@pytest.mark.parametrize("field", ["energy", "von_mises", "det_f"])
def test_render_pngs(run_dir, tmp_path, field, capsys):
    assert main(["render", str(run_dir), "--frames", "2,5", "--field", field,
                 "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.count(".png") == 2
    images = [_image(tmp_path / f"frame_{k:04d}_{field}.png") for k in (2, 5)]
    assert all(img.shape == (480, 800, 3) and _nontrivial(img) for img in images)
    assert not np.array_equal(*images)


@charts
def test_render_frame_selection(run_dir, tmp_path):
    """--steps names frames by step number; the default is the first, middle and last frame."""
    assert main(["render", str(run_dir), "--steps", "20", "--out", str(tmp_path / "s")]) == 0
    assert (tmp_path / "s" / "frame_0002_energy.png").exists()
    assert main(["render", str(run_dir), "--out", str(tmp_path / "d")]) == 0
    assert sorted(p.name for p in (tmp_path / "d").iterdir()) == [
        "frame_0000_energy.png", "frame_0003_energy.png", "frame_0005_energy.png"]


@charts
def test_render_animation(run_dir, tmp_path):
    from PIL import Image

    gif = tmp_path / "beam.gif"
    assert main(["render", str(run_dir), "--frames", "0", "--animate", str(gif),
                 "--stride", "2", "--fps", "10", "--out", str(tmp_path)]) == 0
    with Image.open(gif) as im:
        assert im.n_frames == 4 and im.size == (800, 480)  # frames 0, 2, 4 and the last, 5
        assert im.info["duration"] == 100


@charts
def test_bare_animation_name_goes_beside_the_pictures(run_dir, tmp_path, monkeypatch):
    """--animate run.gif: into OUT (default the run folder), not the current folder;
    ./run.gif: the current folder."""
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "pics"
    assert main(["render", str(run_dir), "--frames", "0", "--animate", "a.gif", "--stride", "5",
                 "--out", str(out)]) == 0
    assert (out / "a.gif").exists() and not (tmp_path / "a.gif").exists()
    assert main(["render", str(run_dir), "--frames", "0", "--animate", "./b.gif", "--stride",
                 "5", "--out", str(out)]) == 0
    assert (tmp_path / "b.gif").exists() and not (out / "b.gif").exists()


def test_picture_data_match_the_simulation(run_dir, cpu):
    """Positions from the stage, fields and forces from the model: as the simulation has them."""
    from warp_fvm.io.runfolder import RunFolder

    run = RunFolder(run_dir)
    sim = Simulation(_scene(), cpu)
    sim.step(10)
    np.testing.assert_allclose(run.positions(1), sim.positions(), rtol=0, atol=1e-6)
    np.testing.assert_allclose(run.velocities(1), sim.velocities(), rtol=0, atol=1e-6)
    assert run.time(1) == pytest.approx(0.01) and run.step(1) == 10
    fields = eval_fields(sim.model, sim.positions())
    sim.diagnostics()
    np.testing.assert_allclose(fields["energy"], sim.energy_densities(), rtol=1e-9, atol=1e-9)
    # At rest, the force is gravity plus the traction (active at t = 0, released at 0.02 s).
    m = sim.model
    free = ~m.fixed_mask
    f0, f1 = nodal_forces(m, m.rest, 0.0), nodal_forces(m, m.rest, 0.03)
    np.testing.assert_allclose(f1.sum(axis=0), [0.0, -9.81 * m.mass[free].sum()], rtol=1e-12,
                               atol=1e-9)
    np.testing.assert_allclose((f0 - f1).sum(axis=0), [0.0, -800.0 * 1.5], rtol=1e-12, atol=1e-9)
    assert (f0[m.fixed_mask] == 0).all()


def test_stress_fields_of_a_uniaxial_stretch():
    """F = diag(a, 1): σ_xx = a S_xx, σ_yy = S_yy / a, σ_zz = λ tr E / a (plane strain)."""
    scene = parse_scene(beam())
    sim = Simulation(scene, "cpu")
    a, lam, mu = 1.2, sim.model.lam, sim.model.mu
    x = sim.model.rest * [a, 1.0]
    f = eval_fields(sim.model, x)
    e = 0.5 * (a * a - 1.0)
    sxx, syy, szz = (lam * e + 2 * mu * e) * a, lam * e / a, lam * e / a
    np.testing.assert_allclose(f["cauchy"][:, 0, 0], sxx, rtol=1e-12)
    np.testing.assert_allclose(f["cauchy"][:, 1, 1], syy, rtol=1e-12)
    np.testing.assert_allclose(f["cauchy"][:, 2, 2], szz, rtol=1e-12)
    np.testing.assert_allclose(f["cauchy"][:, 0, 1], 0.0, atol=1e-9)
    np.testing.assert_allclose(f["von_mises"], abs(sxx - syy), rtol=1e-12)  # σ_yy = σ_zz
    np.testing.assert_allclose(f["det_f"], a, rtol=1e-12)
    stress = Simulation(parse_scene(beam(material__plane="stress")), "cpu").model
    assert (eval_fields(stress, x)["cauchy"][:, 2, 2] == 0).all()


# -- ParaView -------------------------------------------------------------------------------------
def test_vtu_series_reopens_with_the_simulation_values(run_dir, cpu):
    import meshio

    from warp_fvm.io.vtk import read_pvd

    scene = _scene()
    entries = read_pvd(run_dir / "beam.pvd")
    assert [f for _, f in entries] == [f"vtk/frame_{k:04d}.vtu" for k in range(6)]
    np.testing.assert_allclose([t for t, _ in entries], np.arange(6) * 0.01, rtol=1e-12)
    assert sorted(p.name for p in (run_dir / "vtk").iterdir()) == [
        f"frame_{k:04d}.vtu" for k in range(6)]
    sim = Simulation(scene, cpu)
    rest = scene.mesh.vertices
    for k, (_, file) in enumerate(entries):
        if k:
            sim.step(10)
        sim.diagnostics()
        mesh = meshio.read(run_dir / file)
        assert len(mesh.points) == scene.mesh.vertex_count
        assert [len(c.data) for c in mesh.cells] == [scene.mesh.triangle_count]
        np.testing.assert_array_equal(mesh.points[:, :2], rest)
        np.testing.assert_array_equal(mesh.point_data["displacement"][:, :2],
                                      sim.positions() - rest)
        np.testing.assert_array_equal(mesh.point_data["velocity"][:, :2], sim.velocities())
        np.testing.assert_array_equal(mesh.cell_data["energy_density"][0],
                                      sim.energy_densities())
        fields = eval_fields(sim.model, sim.positions())
        stress = mesh.cell_data["stress"][0].reshape(-1, 3, 3)
        np.testing.assert_allclose(stress, fields["cauchy"], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(mesh.cell_data["det_f"][0], fields["det_f"], rtol=1e-12)
        if k:
            assert np.abs(stress).max() > 10.0  # a loaded beam is stressed


def test_vtk_flag_and_resume_keep_every_frame(tmp_path, capsys):
    from warp_fvm.sim.runner import resume_run
    from warp_fvm.io.vtk import read_pvd

    calls = {"n": 0}

    def stop_after_3_frames():
        calls["n"] += 1
        return calls["n"] > 3

    out, options = tmp_path / "r", OutputOptions(vtk=True, plot=False, usd_thickness=0.1,
                                                 usd_color="von_mises")
    part = run_scene(_scene(0.08), "cpu", out, outputs=options,
                     control=RunControl(checkpoint_every=2, should_stop=stop_after_3_frames))
    assert part.interrupted and len(read_pvd(out / "beam.pvd")) == 4
    resume_run(out, "cpu")
    entries = read_pvd(out / "beam.pvd")
    assert [f for _, f in entries] == [f"vtk/frame_{k:04d}.vtu" for k in range(9)]
    # The resumed slab and its colours equal those of an uninterrupted run.
    run_scene(_scene(0.08), "cpu", tmp_path / "w", outputs=options)
    (stage_a, a), (stage_b, b) = (_stage_mesh(out / "beam.usd"),  # stages kept alive
                                  _stage_mesh(tmp_path / "w" / "beam.usd"))
    for attr_a, attr_b in ((a.GetPointsAttr(), b.GetPointsAttr()),
                           (a.GetDisplayColorPrimvar(), b.GetDisplayColorPrimvar())):
        times = attr_a.GetTimeSamples()
        assert times == attr_b.GetTimeSamples() and np.allclose(times, range(9))
        assert all(np.array_equal(attr_a.Get(t), attr_b.Get(t)) for t in times)
    assert main(["run", "free_compressed", "--out", str(tmp_path / "c"), "--vtk", "--no-plot",
                 "--set", "time.duration=0.02"]) == 0
    assert len(read_pvd(tmp_path / "c" / "free_compressed.pvd")) == 3
    assert "free_compressed.pvd" in capsys.readouterr().out


# -- USD ------------------------------------------------------------------------------------------
def _stage_mesh(path):
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(path))
    return stage, UsdGeom.Mesh(stage.GetDefaultPrim().GetChildren()[0])


@pytest.mark.parametrize("options", [{}, {"usd_thickness": 0.1, "usd_color": "energy"},
                                     {"usd_color": "det_f"}])
def test_usd_passes_compliance_check(tmp_path, options):
    from warp_fvm.io.usd import check_compliance

    run_scene(_scene(0.03), "cpu", tmp_path, outputs=OutputOptions(plot=False, **options))
    checker, rules, problems = check_compliance(tmp_path / "beam.usd")
    assert rules and problems == [], (checker, problems)


def test_compliance_check_is_not_vacuous(tmp_path):
    from pxr import Usd, UsdGeom

    from warp_fvm.io.usd import check_compliance

    stage = Usd.Stage.CreateNew(str(tmp_path / "bad.usda"))
    UsdGeom.Mesh.Define(stage, "/World")  # no defaultPrim, upAxis or metersPerUnit
    stage.Save()
    _, _, problems = check_compliance(tmp_path / "bad.usda")
    assert any("metersPerUnit" in p or "upAxis" in p for p in problems), problems


def test_usd_slab_is_closed_and_outward(tmp_path):
    scene = _scene(0.03)
    run_scene(scene, "cpu", tmp_path, outputs=OutputOptions(plot=False, usd_thickness=0.2,
                                                          usd_color="von_mises"))
    _, mesh = _stage_mesh(tmp_path / "beam.usd")
    counts = np.array(mesh.GetFaceVertexCountsAttr().Get())
    indices = np.array(mesh.GetFaceVertexIndicesAttr().Get())
    n, T = scene.mesh.vertex_count, scene.mesh.triangle_count
    assert not mesh.GetDoubleSidedAttr().Get()
    assert (counts[: 2 * T] == 3).all() and (counts[2 * T:] == 4).all()
    faces = np.split(indices, np.cumsum(counts)[:-1])
    # Closed and consistently oriented: each directed edge once, its reverse once.
    directed = [(int(f[i]), int(f[(i + 1) % len(f)])) for f in faces for i in range(len(f))]
    assert len(set(directed)) == len(directed) and set(directed) == {(b, a) for a, b in directed}
    for frame in (0, 3):
        p = np.array(mesh.GetPointsAttr().Get(frame), dtype=np.float64)
        assert p.shape == (2 * n, 3)
        np.testing.assert_allclose(p[:n, 2], -0.1)
        np.testing.assert_allclose(p[n:, 2], 0.1)
        np.testing.assert_array_equal(p[:n, :2], p[n:, :2])
        # Signed volume by the divergence theorem (faces fanned into triangles) = area × thickness.
        volume = sum(np.dot(p[f[0]], np.cross(p[f[i]], p[f[i + 1]])) / 6.0
                     for f in faces for i in range(1, len(f) - 1))
        area = signed_areas(p[:n, :2], scene.mesh.triangles).sum()
        assert volume == pytest.approx(0.2 * area, rel=1e-6) and area > 0.9 * 3.0 * 1.5
        if frame == 3:  # render reads the slab's bottom layer as the mesh
            from warp_fvm.io.runfolder import RunFolder

            np.testing.assert_array_equal(RunFolder(tmp_path).positions(3), p[:n, :2])
    colors = mesh.GetDisplayColorPrimvar()
    assert colors.GetInterpolation() == "uniform"
    from pxr import UsdGeom

    stress = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("vonMisesStress")
    all_colors = [np.array(colors.Get(t)) for t in colors.GetAttr().GetTimeSamples()]
    assert len(all_colors) == 4 and all(len(c) == len(counts) for c in all_colors)
    assert all(((c >= 0) & (c <= 1)).all() for c in all_colors)
    # Coloured over the range across all frames: the largest stress of the run gets the top colour.
    peak = max(float(np.max(stress.Get(t))) for t in stress.GetAttr().GetTimeSamples())
    top = [c[np.argmax(stress.Get(t))] for t, c in zip(stress.GetAttr().GetTimeSamples(),
                                                       all_colors)
           if np.max(stress.Get(t)) == np.float32(peak)]
    from warp_fvm.io.usd import colormap

    np.testing.assert_allclose(top[0], colormap([1.0], 0.0, 1.0)[0], rtol=1e-6)


# -- bad input ------------------------------------------------------------------------------------
@charts
@pytest.mark.parametrize("args, expected", [
    (["render", "{tmp}/nowhere"], "{tmp}/nowhere: no such run folder"),
    (["render", "{tmp}"], "no run.json"),
    (["render", "{run}", "--frames", "0,6"], "--frames: 6: frame out of range: the run has 6"),
    (["render", "{run}", "--frames", "a,b"], "--frames: \"a,b\": must be comma-separated"),
    (["render", "{run}", "--steps", "15"], "--steps: 15: no frame was written at this step"),
    (["render", "{run}", "--field", "pressure"], "--field: \"pressure\": unknown field"),
    (["render", "{run}", "--animate", "a.avi"], "--animate: \"a.avi\": animation must"),
    (["render", "{run}", "--stride", "0"], "--stride: 0: must be >= 1"),
    (["run", "free_compressed", "--out", "{tmp}/x", "--usd-color", "red"],
     "--usd-color: \"red\": unknown field"),
    (["run", "free_compressed", "--out", "{tmp}/x", "--usd-thickness=-1"],
     "--usd-thickness: -1.0: must be"),
])
def test_bad_input_exits_2_with_one_line(args, expected, run_dir, tmp_path, capsys):
    fill = {"tmp": str(tmp_path), "run": str(run_dir)}
    capsys.readouterr()
    assert main([a.format(**fill) for a in args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and expected.format(**fill) in err
    assert not (tmp_path / "x").exists()


@charts
def test_render_a_run_without_usd(tmp_path, capsys):
    run_scene(_scene(0.01), "cpu", tmp_path, outputs=OutputOptions(usd=False, plot=False))
    assert main(["render", str(tmp_path)]) == 2
    assert "beam.usd: no USD stage" in capsys.readouterr().err


@charts
def test_mp4_without_ffmpeg_suggests_gif(run_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    assert main(["render", str(run_dir), "--animate", str(tmp_path / "a.mp4")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "imageio-ffmpeg" in err and ".gif" in err


# -- examples -------------------------------------------------------------------------------------
def test_examples_build_their_scenes(cpu):
    import runpy

    from conftest import ROOT

    code = runpy.run_path(str(ROOT / "examples" / "scene_in_code.py"))
    scene = code["tapered_scene"]()
    assert scene.mesh.triangle_count == 128 and set(scene.mesh.sides) >= {"left", "right"}
    sim = Simulation(scene, cpu)
    sim.step(10)
    sim.check(sim.diagnostics())
    scan = runpy.run_path(str(ROOT / "examples" / "tip_deflection_scan.py"))
    from warp_fvm import load_scene

    assert scan["beam_theory"](1.0e5, load_scene("cantilever_gravity")) == pytest.approx(
        2 * 100 * 9.81 * 1.5 * 3.0**4 / (8 * 1.0e5 / (1 - 0.09) * 1.5**3 / 12))
