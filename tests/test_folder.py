"""One run per folder: the lock, a folder holding another run, checkpoints bound to their run,
the output path checked before a run starts, tampered run.json and checkpoint.npz refused."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile

import numpy as np
import pytest

from conftest import ROOT, one_error_line
from warp_fvm.cli import main

ENV = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
SHORT = ["--set", "time.duration=0.1", "--quiet", "--no-plot"]




def _snapshot(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_second_run_into_a_locked_folder_exits_2_naming_the_holder(tmp_path, capfd):
    out = tmp_path / "o"
    first = subprocess.Popen([sys.executable, "-m", "warp_fvm", "run", "cantilever_gravity",
                              "--out", str(out), "--quiet", "--set", "time.duration=1e4",
                              "--checkpoint-every", "5"], env=ENV, stderr=subprocess.PIPE,
                             text=True)
    partial = out / "series.csv.partial"
    deadline = time.time() + 60
    while not (partial.exists() and partial.read_text().count("\n") > 3):
        assert time.time() < deadline and first.poll() is None
        time.sleep(0.05)
    for argv in (["run", "cantilever_gravity", "--out", str(out), *SHORT],
                 ["resume", str(out), "--quiet"],
                 ["run", "free_compressed", "--out", str(out), "--overwrite", *SHORT]):
        assert main(argv) == 2
        line = one_error_line(capfd)
        assert f"{out}: is in use by another run (pid {first.pid} on host " in line, line
    first.send_signal(signal.SIGINT)
    _, err = first.communicate(timeout=60)
    assert first.returncode == 130, err
    steps = [int(r.split(",")[0]) for r in (out / "series.csv").read_text().splitlines()[1:]]
    assert steps[0] == 0 and steps == sorted(steps) and len(set(steps)) == len(steps)
    assert not (out / ".warp-fvm.lock").exists()


def test_a_stale_lock_is_taken_over_with_a_warning(tmp_path, capfd):
    out = tmp_path / "o"
    out.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (out / ".warp-fvm.lock").write_text(json.dumps({"pid": dead.pid, "host": os.uname()[1],
                                                    "command": "run"}))
    assert main(["run", "free_compressed", "--out", str(out), *SHORT]) == 0
    line = one_error_line(capfd)
    assert line.startswith(f"warning: {out}: taking over the lock of a run that is no longer "
                           f"running (pid {dead.pid} on host "), line
    assert not (out / ".warp-fvm.lock").exists() and (out / "series.csv").exists()


def test_a_folder_holding_another_run_is_refused_unless_overwrite(tmp_path, capfd):
    out = tmp_path / "o"
    assert main(["run", "traction_release", "--out", str(out), "--vtk", "--checkpoint-every",
                 "2", "--set", "time.duration=0.05", "--quiet"]) == 0
    (out / "notes.txt").write_text("mine")
    before = _snapshot(out)
    assert main(["run", "free_compressed", "--out", str(out), *SHORT]) == 2
    assert "holds another run" in one_error_line(capfd) and _snapshot(out) == before
    assert main(["run", "free_compressed", "--out", str(out), "--overwrite", *SHORT]) == 0
    capfd.readouterr()
    names = sorted(p.name for p in out.iterdir())
    assert names == ["free_compressed.usd", "free_compressed_clips", "notes.txt", "run.json",
                     "series.csv"], names  # the old stage, VTU series, checkpoint are gone
    assert (out / "notes.txt").read_text() == "mine"
    # The old checkpoint cannot come back into the new run: there is none to resume from.
    assert main(["resume", str(out), "--quiet"]) == 2
    assert "no checkpoint to resume from" in one_error_line(capfd)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished run with a checkpoint, and a second run of another material and options."""
    base = tmp_path_factory.mktemp("finished")
    for name, extra in (("a", []), ("b", ["--set", "material.young=2e5", "--no-usd"])):
        assert main(["run", "cantilever_gravity", "--out", str(base / name), "--quiet",
                     "--no-plot", "--checkpoint-every", "3", "--set", "time.duration=0.1",
                     *extra]) == 0
    return base


def test_a_checkpoint_of_another_run_is_refused(finished, tmp_path, capfd):
    """Same mesh and precision (the arrays fit), another scene: refused by its run hash; and
    even the same scene and options, but another run (its run id)."""
    b = tmp_path / "b"
    shutil.copytree(finished / "b", b)
    shutil.copy(finished / "a" / "checkpoint.npz", b / "checkpoint.npz")
    before = _snapshot(b)
    assert main(["resume", str(b), "--quiet"]) == 2
    assert one_error_line(capfd) == (f"error: {b / 'checkpoint.npz'}: cannot read checkpoint: it "
                                f"belongs to another run (its scene, options or run id differ "
                                f"from run.json)")
    assert _snapshot(b) == before
    again = tmp_path / "again"
    assert main(["run", "cantilever_gravity", "--out", str(again), "--quiet", "--no-plot",
                 "--checkpoint-every", "3", "--set", "time.duration=0.1"]) == 0
    shutil.copy(finished / "a" / "checkpoint.npz", again / "checkpoint.npz")
    assert main(["resume", str(again), "--quiet"]) == 2
    assert "belongs to another run" in one_error_line(capfd)


def _tamper_npz(path, edit):
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    edit(arrays)
    np.savez(path, **arrays)


def _set(key, value):
    return lambda a: a.__setitem__(key, value)


def _del(key):
    return lambda a: a.pop(key)


CHECKPOINT_TAMPERING = {
    "v_wrong_shape": (lambda a: a.__setitem__("state_v", a["state_v"][:-1]),
                      "state_v has shape"),
    "v_transposed": (lambda a: a.__setitem__("state_v", a["state_v"].T.copy()),
                     "state_v has shape"),
    "v_float32": (lambda a: a.__setitem__("state_v", a["state_v"].astype(np.float32)),
                  "state_v has dtype float32"),
    "x_nan": (lambda a: a["state_x"].__setitem__((3, 0), np.nan), "not finite"),
    "step_negative": (_set("step", np.int64(-10)), "step = -10 is not an output frame"),
    "step_past_the_end": (_set("step", np.int64(10**6)), "is not an output frame"),
    "step_between_frames": (_set("step", np.int64(13)), "step = 13 is not an output frame"),
    "clock_differs": (lambda a: a["state_clock"].__setitem__(0, 7), "the clock (7) differs"),
    "x0_moved": (lambda a: a["x0"].__setitem__((5, 1), 9.0), "x0 differs"),
    "fixed_vertex_moved": (lambda a: a["state_x"].__setitem__(0, a["state_x"][0] + 1.0),
                           "fixed vertices have moved"),
    "step_missing": (_del("step"), "the array 'step' is missing"),
    "hash_missing": (_del("run_hash"), "records no run hash"),
    "extra_array": (_set("evil", np.zeros(3)), "unexpected"),
    "detectors_inf": (lambda a: a["detectors"].__setitem__((0, 1), np.inf), "infinities"),
}


@pytest.mark.parametrize("case", sorted(CHECKPOINT_TAMPERING))
def test_a_tampered_checkpoint_is_refused(case, finished, tmp_path, capfd):
    edit, words = CHECKPOINT_TAMPERING[case]
    out = tmp_path / "a"
    shutil.copytree(finished / "a", out)
    _tamper_npz(out / "checkpoint.npz", edit)
    before = _snapshot(out)
    assert main(["resume", str(out), "--quiet"]) == 2
    line = one_error_line(capfd)
    assert line.startswith(f"error: {out / 'checkpoint.npz'}: cannot read checkpoint: ") \
        and words in line, line
    assert _snapshot(out) == before


@pytest.mark.parametrize("case", ["garbage", "truncated", "pickled", "big_member", "fifo",
                                  "directory"])
def test_a_checkpoint_that_is_not_one_is_refused(case, finished, tmp_path, capfd):
    out = tmp_path / "a"
    shutil.copytree(finished / "a", out)
    path = out / "checkpoint.npz"
    data = path.read_bytes()
    path.unlink()
    if case == "garbage":
        path.write_bytes(b"PK\x03\x04 not a zip" * 10)
    elif case == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif case == "pickled":
        np.savez(path, step=np.array([object()], dtype=object))
    elif case == "big_member":
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("x0.npy", b"\0" * 10**6)
    elif case == "fifo":
        os.mkfifo(path)
    else:
        path.mkdir()
    assert main(["resume", str(out), "--quiet"]) == 2
    line = one_error_line(capfd)
    assert line.startswith(f"error: {path}: ") and ("cannot read checkpoint" in line or
                                                   "not a regular file" in line), line


RUN_JSON_TAMPERING = {
    "not_json": (b"{not json", "not JSON"),
    "a_list": (b"[1, 2]", "not a JSON object"),
    "no_scene": (b'{"options": {}}', "the key 'scene'"),
    "scene_a_string": (b'{"scene": "x"}', "the key 'scene'"),
    "usd_a_string": (None, "options.usd must be true or false"),
    "checkpoint_every_negative": (None, "options.checkpoint_every must be null or an integer"),
    "assembly_unknown": (None, "options.assembly must be one of"),
    "thickness_huge": (None, "options.usd_thickness must be a number"),
    "deep": (b'{"scene": ' + b"[" * 100000 + b"]" * 100000 + b"}", "nested too deeply"),
    "scene_invalid": (None, "its scene is not valid"),
}
EDITS = {"usd_a_string": ("options", "usd", "yes"),
         "checkpoint_every_negative": ("options", "checkpoint_every", -1),
         "assembly_unknown": ("options", "assembly", "sideways"),
         "thickness_huge": ("options", "usd_thickness", 1e308),
         "scene_invalid": ("scene", "name", "../up")}


@pytest.mark.parametrize("case", sorted(RUN_JSON_TAMPERING))
def test_a_tampered_run_json_is_refused(case, finished, tmp_path, capfd):
    text, words = RUN_JSON_TAMPERING[case]
    out = tmp_path / "a"
    shutil.copytree(finished / "a", out)
    if text is None:
        info = json.loads((out / "run.json").read_text())
        section, key, value = EDITS[case]
        info[section][key] = value
        text = json.dumps(info).encode()
    (out / "run.json").write_bytes(text)
    before = _snapshot(out)
    for argv in (["resume", str(out), "--quiet"], ["render", str(out)]):
        assert main(argv) == 2
        line = one_error_line(capfd)
        assert line.startswith(f"error: {out / 'run.json'}: cannot read run.json: ") and \
            words in line, line
    assert _snapshot(out) == before


@pytest.mark.parametrize("kind", ["empty", "a_file", "under_a_file", "long_name", "long_path",
                                  "read_only"])
def test_the_output_path_is_checked_before_the_run(kind, tmp_path, capfd):
    (tmp_path / "f").write_text("x")
    out = {"empty": "", "a_file": str(tmp_path / "f"), "under_a_file": str(tmp_path / "f/o"),
           "long_name": str(tmp_path / ("n" * 300)),
           "long_path": str(tmp_path / "/".join(["d" * 200] * 25)),
           "read_only": str(tmp_path / "ro" / "o")}[kind]
    words = {"empty": "must name a folder", "a_file": "exists and is not a folder",
             "under_a_file": "is a file", "long_name": "longer than 255 bytes",
             "long_path": "is longer than", "read_only": "read-only file system"}[kind]
    if kind == "read_only":
        (tmp_path / "ro").mkdir()
        if subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs",
                           str(tmp_path / "ro")], capture_output=True).returncode:
            pytest.skip("cannot mount a read-only tmpfs here (needs root)")
    try:
        assert main(["run", "free_compressed", "--out", out, *SHORT]) == 2
        line = one_error_line(capfd)
        assert line.startswith("error: --out: ") and words in line, line
    finally:
        if kind == "read_only":
            subprocess.run(["umount", str(tmp_path / "ro")])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["f"] + (["ro"] if kind == "read_only" else []))


@pytest.fixture(scope="module")
def with_vtk(tmp_path_factory):
    out = tmp_path_factory.mktemp("vtk") / "run"
    assert main(["run", "free_compressed", "--out", str(out), "--quiet", "--vtk", "--no-plot",
                 "--checkpoint-every", "2", "--set", "time.duration=0.05"]) == 0
    return out


def _fifo(path):
    path.unlink()
    os.mkfifo(path)


DAMAGE = {
    "series_fifo": (lambda o: _fifo(o / "series.csv"), "the series is a FIFO"),
    "series_cut": (lambda o: (o / "series.csv").write_text("step,time\n0,0"),
                   "the series holds no rows, not up to the checkpoint's step"),
    "pvd_fifo": (lambda o: _fifo(o / "free_compressed.pvd"), "the ParaView index is a FIFO"),
    "pvd_garbage": (lambda o: (o / "free_compressed.pvd").write_text("garbage"),
                    "cannot read the ParaView index to continue it"),
    "stage_garbage": (lambda o: (o / "free_compressed.usd").write_bytes(os.urandom(300)),
                      "cannot read the USD stage to continue it"),
    "chunk_garbage": (lambda o: (o / "free_compressed_clips" / "chunk_00000.usdc")
                      .write_bytes(os.urandom(3000)), "cannot read this chunk"),
}


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_resume_refuses_outputs_it_cannot_continue_whole(case, with_vtk, tmp_path, capfd):
    """Outputs replaced by a FIFO, cut short or damaged: exit 2 naming the file, never a hang,
    a traceback or a stage with a gap."""
    damage, words = DAMAGE[case]
    out = tmp_path / "run"
    shutil.copytree(with_vtk, out)
    damage(out)
    assert main(["resume", str(out), "--quiet"]) == 2
    line = one_error_line(capfd)
    assert line.startswith(f"error: {out}/") and words in line, line
    assert not (out / ".warp-fvm.lock").exists()
