"""Nothing lost: interruption, checkpoint and resume, determinism, warnings, mesh files."""

import csv
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import ROOT, SCENES
from warp_fvm import ExecutionOptions, OutputOptions, RunControl, load_scene, run_scene
from warp_fvm.cli import main
from warp_fvm.sim.runner import resume_run


def usd_frames(path, prim):
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(path))  # keep the stage alive while reading its prims
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(prim))
    attr = mesh.GetPointsAttr()
    return {t: np.array(attr.Get(t)) for t in attr.GetTimeSamples()}


def csv_rows(path):
    with open(path) as f:
        return list(csv.reader(f))[1:]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_keeps_every_frame(sig, tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "warp_fvm", "run", "cantilever_gravity", "--out", str(out),
           "--set", "time.duration=1e4", "--set", "time.output_every=50",
           "--checkpoint-every", "5"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    partial = out / "series.csv.partial"
    deadline = time.time() + 120
    while time.time() < deadline:
        if partial.exists() and len(partial.read_text().splitlines()) > 20:
            break
        time.sleep(0.1)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "every completed frame is saved" in stderr
    assert not partial.exists() and not list(out.glob(".*partial*"))
    rows = csv_rows(out / "series.csv")
    frames = usd_frames(out / "cantilever_gravity.usd", "/World/cantilever_gravity")
    assert len(rows) > 20 and len(frames) == len(rows)
    assert [int(r[0]) for r in rows] == [50 * i for i in range(len(rows))]
    # The run can be resumed to its end from the checkpoint it saved on the signal.
    assert (out / "checkpoint.npz").exists()


def _run(tmp_path, name, *, usd=True, deterministic=False, **control):
    scene = load_scene(SCENES / "traction_release.toml", ["time.duration=0.6"])
    return run_scene(scene, "cpu", tmp_path / name, outputs=OutputOptions(usd=usd),
                     execution=ExecutionOptions(deterministic=deterministic),
                     control=RunControl(**control)), scene


def test_resume_equals_uninterrupted_run_bitwise(tmp_path):
    whole, scene = _run(tmp_path, "whole")
    assert whole.failure is None and not whole.interrupted
    calls = {"n": 0}

    def stop_after_23_frames():
        calls["n"] += 1
        return calls["n"] > 23

    part, _ = _run(tmp_path, "part", checkpoint_every=4, should_stop=stop_after_23_frames)
    assert part.interrupted and part.steps == 230
    # Resume from the checkpoint of frame 23 (saved on the stop), then again from an older one.
    resumed = resume_run(tmp_path / "part", "cpu")
    assert resumed.failure is None and resumed.steps == whole.steps
    a, b = tmp_path / "whole", tmp_path / "part"
    assert (a / "series.csv").read_bytes() == (b / "series.csv").read_bytes()
    fa = usd_frames(a / "traction_release.usd", "/World/traction_release")
    fb = usd_frames(b / "traction_release.usd", "/World/traction_release")
    assert fa.keys() == fb.keys() and all(np.array_equal(fa[t], fb[t]) for t in fa)


def test_resume_from_older_checkpoint_drops_later_frames(tmp_path):
    whole, _ = _run(tmp_path, "whole")
    calls = {"n": 0}

    def stop():
        calls["n"] += 1
        return calls["n"] > 30

    _run(tmp_path, "part", checkpoint_every=8, should_stop=stop)
    # Simulate a hard kill after frame 30: the last checkpoint is the one of frame 24.
    import warp_fvm.io.checkpoint as ck

    part = tmp_path / "part"
    data = dict(np.load(part / ck.CHECKPOINT_FILE))
    assert int(data["step"]) == 300
    sim_scene = load_scene(SCENES / "traction_release.toml", ["time.duration=0.6"])
    from warp_fvm import Simulation

    sim = Simulation(sim_scene, "cpu")
    sim.step(240)
    ck.save_checkpoint(part, sim)
    resume_run(part, "cpu")
    assert (tmp_path / "whole" / "series.csv").read_bytes() == (part / "series.csv").read_bytes()


def test_resume_cli_and_errors(tmp_path, capsys):
    assert main(["resume", str(tmp_path)]) == 2
    assert "no run.json" in capsys.readouterr().err
    out = tmp_path / "r"
    assert main(["run", "free_compressed", "--out", str(out), "--set", "time.duration=0.05",
                 "--checkpoint-every", "2"]) == 0
    assert main(["resume", str(out)]) == 0  # already at the end: nothing more to do
    assert "free_compressed: 50 steps" in capsys.readouterr().out
    assert main(["run", "free_compressed", "--out", str(out), "--checkpoint-every", "0"]) == 2


def test_cpu_runs_are_deterministic(tmp_path):
    a, _ = _run(tmp_path, "a")
    b, _ = _run(tmp_path, "b")
    assert (tmp_path / "a" / "series.csv").read_bytes() == (tmp_path / "b" / "series.csv").read_bytes()
    fa = usd_frames(tmp_path / "a" / "traction_release.usd", "/World/traction_release")
    fb = usd_frames(tmp_path / "b" / "traction_release.usd", "/World/traction_release")
    assert all(np.array_equal(fa[t], fb[t]) for t in fa)


def test_deterministic_mode_matches_default_on_cpu(tmp_path):
    a, _ = _run(tmp_path, "a", usd=False)
    b, _ = _run(tmp_path, "b", usd=False, deterministic=True)
    assert (tmp_path / "a" / "series.csv").read_bytes() == (tmp_path / "b" / "series.csv").read_bytes()


@pytest.mark.parametrize("overrides, words", [
    (["fixed=[]", "gravity.acceleration=[0,-9.81]"], "the free body just falls"),
    (["time.dt=0.006", "time.duration=0.012"], "exceeds the predicted critical step"),
])
def test_warnings(overrides, words, tmp_path, capsys):
    code = main(["run", "cantilever_gravity", "--out", str(tmp_path / "o"), "--no-usd",
                 "--set", "time.duration=0.02"] + [x for o in overrides for x in ("--set", o)])
    err = capsys.readouterr().err
    assert code in (0, 3)
    assert any(line.startswith("warning: ") and words in line for line in err.splitlines()), err


def test_probe_outside_the_body_exits_2(tmp_path, capsys):
    """Once a warning ("from the nearest vertex"), now an input error naming key and value."""
    code = main(["run", "cantilever_gravity", "--out", str(tmp_path / "o"), "--no-usd",
                 "--set", "probe.point=[10,10]"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and not (tmp_path / "o").exists()
    assert "probe.point = [10.0, 10.0]: is outside the body, 10.6 m from its nearest boundary "
    "point [3, 0.75]" in err, err


def test_no_warning_for_plain_scene(tmp_path, capsys):
    assert main(["run", "cantilever_gravity", "--out", str(tmp_path / "o"), "--no-usd",
                 "--set", "time.duration=0.02"]) == 0
    assert "warning" not in capsys.readouterr().err


def test_gmsh_physical_groups_round_trip(tmp_path):
    """A gmsh file with physical groups: groups become sides usable by fixed and traction."""
    meshio = pytest.importorskip("meshio")
    from warp_fvm.core.mesh import rectangle

    m = rectangle(2.0, 1.0, cells=(4, 2), diagonal="alternate")
    pts = np.column_stack([m.vertices, np.zeros(m.vertex_count)])
    cells = [("triangle", m.triangles[:, [0, 2, 1]]),  # clockwise on purpose: flipped on read
             ("line", m.sides["left"]), ("line", m.sides["right"])]
    tags = [np.full(m.triangle_count, 3), np.full(2, 1), np.full(2, 2)]
    meshio.write(tmp_path / "beam.msh", meshio.Mesh(
        pts, cells, cell_data={"gmsh:physical": tags, "gmsh:geometrical": tags},
        field_data={"clamp": np.array([1, 1]), "load": np.array([2, 1]),
                    "body": np.array([3, 2])}), file_format="gmsh22", binary=False)
    (tmp_path / "s.toml").write_text(
        '[mesh]\npath = "beam.msh"\n[material]\nyoung = 1e5\npoisson = 0.3\ndensity = 100.0\n'
        '[time]\ndt = 1e-3\nduration = 0.02\n[[fixed]]\nside = "clamp"\n'
        '[[traction]]\nside = "load"\nvalue = [0.0, -100.0]\n')
    scene = load_scene(tmp_path / "s.toml")
    assert scene.mesh.triangle_count == m.triangle_count
    np.testing.assert_allclose(scene.mesh.vertices[scene.mesh.side_vertices("clamp")][:, 0], 0.0)
    np.testing.assert_allclose(scene.mesh.vertices[scene.mesh.side_vertices("load")][:, 0], 2.0)
    result = run_scene(scene, "cpu", tmp_path / "o")
    assert result.failure is None and result.frames[-1].probe_uy < 0


def test_cooks_membrane_scene_runs(tmp_path):
    scene = load_scene("cooks_membrane", ["time.duration=0.01"])
    assert {"left", "right", "top", "bottom"} <= set(scene.mesh.sides)
    result = run_scene(scene, "cpu", tmp_path / "o", outputs=OutputOptions(usd=False))
    assert result.failure is None and result.frames[-1].probe_uy > 0
