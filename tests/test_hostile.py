"""Hostile input beyond tests/corpus: special files as scene, mesh and run files, hostile flags
and --set values, a mesh too large for the memory; and a property test of the contract: any
hostile scene, overrides and folder state give exit 0, 2 or 3, never a traceback, only our own
lines on stderr, and no file outside the run folder."""

import json
import math
import os
import resource
import shutil
import socket
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from conftest import ROOT, SCENES
from warp_fvm.cli import main

ENV = dict(os.environ, PYTHONPATH=str(ROOT))
OURS = ("error: ", "warning: ", "info: ", "progress: ", "interrupted ")


def _contract(capfd, code, expect_code=None):
    """stderr holds only our lines, at most one error line, no traceback; returns them."""
    captured = capfd.readouterr()
    lines = [ln for ln in captured.err.splitlines() if ln.strip()]
    assert "Traceback" not in captured.err, captured.err
    assert all(ln.startswith(OURS) for ln in lines), captured.err
    assert sum(ln.startswith("error: ") for ln in lines) <= 1, captured.err
    if expect_code is not None:
        assert code == expect_code, captured.err
    return lines


def _special(kind, path):
    """Make ``path`` a FIFO, a socket, a directory, a link to /dev/zero or a sparse file."""
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "socket":
        s = socket.socket(socket.AF_UNIX)
        s.bind(str(path))
        s.close()
    elif kind == "directory":
        path.mkdir()
    elif kind == "dev_zero":
        path.symlink_to("/dev/zero")
    else:  # a sparse file past the limit (64 MiB scenes, 512 MiB meshes)
        with open(path, "wb") as f:
            f.truncate(2 * 2**30)
    return path


SPECIAL = {"fifo": "a FIFO (named pipe), not a regular file",
           "socket": "a socket, not a regular file",
           "directory": "a directory, not a regular file",
           "dev_zero": "a character device, not a regular file",
           "sparse": "2 GiB, more than the limit of"}


@pytest.mark.parametrize("kind", sorted(SPECIAL))
def test_special_files_as_scene_and_mesh_are_refused_without_blocking(kind, tmp_path, capfd):
    scene = _special(kind, tmp_path / "scene.toml")
    code = main(["run", str(scene), "--out", str(tmp_path / "o")])
    line = _contract(capfd, code, 2)[0]
    assert line.startswith(f"error: {scene}: the scene file is {SPECIAL[kind]}"), line
    mesh = _special(kind, tmp_path / "m.msh")
    text = (SCENES / "cooks_membrane.toml").read_text()
    (tmp_path / "s.toml").write_text(text.replace('"meshes/cook.msh"', f'"{mesh}"'))
    code = main(["run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o")])
    line = _contract(capfd, code, 2)[0]
    assert f"s.toml: mesh.path = " in line and f": the mesh file is {SPECIAL[kind]}" in line, line
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args, words", [
    (["--usd-thickness", "1e308"], "--usd-thickness: 1e+308: must be a number in [0, 1e+30]"),
    (["--usd-thickness", "nan"], "--usd-thickness: nan: must be a number"),
    (["--usd-thickness", "-1"], "--usd-thickness: -1.0: must be a number"),
    (["--usd-fps", "inf"], "--usd-fps: inf: must be a finite number > 0"),
    (["--checkpoint-every", "-3"], "--checkpoint-every: -3: must be >= 1"),
    (["--vtk-compress", "zlib"], "--vtk-compress: \"zlib\": does nothing without its output (add"),
    (["--no-usd", "--usd-color", "energy"], "--usd-color: \"energy\": does nothing without its"),
    (["--no-usd", "--usd-thickness", "0.1"], "--usd-thickness: 0.1: does nothing without its"),
    (["--set", "material.young=1e5\nmaterial.density=1"], "may not contain a line break"),
    (["--set", "material.young=1e5\r"], "may not contain a line break"),
    (["--set", "material.young=1\x00"], "may not contain a line break"),
    (["--set", "traction.0.side=right"], "--set: traction.0: the scene has no [[traction]]"),
    (["--set", "fixed.5.side=left"], "--set: fixed.5: no entry 5 (there are 1)"),
    (["--set", "material.young=" + "[" * 5000 + "]" * 5000], "nests arrays or tables"),
    (["--set", ".".join(["k"] * 3000) + "=1"], "nests tables and arrays more than 32 levels"),
    (["--set", "name=\"" + "n" * 300 + "\""], "may hold only letters"),
    (["--device", "cuda:7"], "--device: \"cuda:7\": device not available"),
    (["--device", "tpu"], "--device: \"tpu\": device not available"),
])
def test_hostile_flags_exit_2_with_one_line(args, words, tmp_path, capfd):
    out = tmp_path / "o"
    code = main(["run", "cantilever_gravity", "--out", str(out), "--quiet"] + args)
    lines = _contract(capfd, code, 2)
    assert len(lines) == 1 and words in lines[0], lines
    assert not out.exists()


@pytest.mark.parametrize("argv", [["run", "--bogus"], ["frob"], [],
                                  ["run", "--usd-thickness", "thick"]])
def test_usage_errors_are_one_line(argv, capfd):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    lines = _contract(capfd, 2, 2)
    assert len(lines) == 1 and lines[0].startswith("error: warp-fvm") and "--help" in lines[0]


def test_cuda_without_a_gpu_gives_one_line_without_warp_noise(tmp_path):
    """Warp's own lines about the missing driver are folded into ours (a subprocess: they are
    printed by native code on file descriptor 2)."""
    import warp as wp

    wp.init()
    if wp.is_cuda_available():
        pytest.skip("a CUDA device is available here")
    proc = subprocess.run([sys.executable, "-m", "warp_fvm", "run", "--device", "cuda",
                           "--out", str(tmp_path / "o")], env=ENV, capture_output=True,
                          text=True, cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: --device: "cuda": device not '
                                                   'available (available: cpu'), proc.stderr


def test_a_mesh_too_large_for_the_memory_exits_2(tmp_path):
    """20 million cells are within the cell limit, not within 1.5 GB of address space."""
    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (1500 * 2**20,) * 2)

    proc = subprocess.run([sys.executable, "-m", "warp_fvm", "run", "cantilever_gravity",
                           "--out", str(tmp_path / "o"), "--set", "mesh.cells=[4000,5000]"],
                          env=ENV, capture_output=True, text=True, preexec_fn=limit,
                          timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == [
        f"error: {SCENES.parent / 'warp_fvm' / 'scenes' / 'cantilever_gravity.toml'}: mesh: "
        f"the mesh does not fit in this machine's memory"] or \
        "does not fit in this machine's memory" in proc.stderr, proc.stderr
    assert not (tmp_path / "o").exists()


def test_a_warp_allocation_failure_is_an_input_error(tmp_path, capfd, monkeypatch):
    """Warp says "Failed to allocate N bytes on device" (a RuntimeError) when the model does
    not fit: exit 2 naming the mesh, nothing written."""
    from warp_fvm.sim import runner

    def fail(*args, **kwargs):
        raise RuntimeError("Failed to allocate 32000000 bytes on device 'cpu'")

    monkeypatch.setattr(runner, "Simulation", fail)
    code = main(["run", "free_compressed", "--out", str(tmp_path / "o"), "--quiet"])
    line = _contract(capfd, code, 2)[0]
    assert "mesh: the model (" in line and "does not fit in the memory" in line, line
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args, words", [
    (["--animate", "a.gif", "--fps", "1e-300"], "--fps: 1e-300: must be between 0.001 and 1000"),
    (["--animate", "a.gif", "--fps", "inf"], "--fps: inf: must be between"),
    (["--animate", "/nonexistent/c.gif"], '--animate: "/nonexistent/c.gif": its folder does '
                                          'not exist'),
    (["--out", "{out}/series.csv"], "exists and is not a folder"),
])
def test_hostile_render_flags_exit_2(args, words, tmp_path, capfd):
    pytest.importorskip("matplotlib")
    pytest.importorskip("imageio")
    out = tmp_path / "o"
    assert main(["run", "free_compressed", "--out", str(out), "--quiet", "--no-plot",
                 "--set", "time.duration=0.02"]) == 0
    capfd.readouterr()
    code = main(["render", str(out), *[a.format(out=out) for a in args]])
    lines = _contract(capfd, code, 2)
    assert len(lines) == 1 and words.format(out=out) in lines[0], lines


def test_render_of_damaged_stages_exits_2(tmp_path, capfd):
    out = tmp_path / "o"
    assert main(["run", "free_compressed", "--out", str(out), "--quiet", "--no-plot",
                 "--set", "time.duration=0.02"]) == 0
    stage = out / "free_compressed.usd"
    chunk = out / "free_compressed_clips" / "chunk_00000.usdc"
    saved = chunk.read_bytes()
    chunk.unlink()
    code = main(["render", str(out)])
    assert "a chunk of the USD stage is missing" in _contract(capfd, code, 2)[0]
    chunk.write_bytes(saved)
    stage.write_bytes(os.urandom(200))
    code = main(["render", str(out)])
    assert "cannot read the USD stage" in _contract(capfd, code, 2)[0]


# -- the property test ---------------------------------------------------------------------------
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else
                                            "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(x)}" for k, x in v.items()) + "}"


def to_toml(data: dict) -> str:
    """A dict as TOML, every value inline (tables as inline tables)."""
    return "".join(f"{json.dumps(str(k))} = {_toml_value(v)}\n" for k, v in data.items())


BASE = {"name": "hostile", "mesh": {"shape": "rectangle", "length": 2.0, "height": 1.0,
                                    "cells": [2, 1]},
        "material": {"young": 1e5, "poisson": 0.3, "density": 100.0},
        "time": {"dt": 1e-3, "duration": 0.004, "output_every": 2},
        "fixed": [{"side": "left"}], "gravity": {"acceleration": [0.0, -9.81]}}
KEYS = [("name",), ("precision",), ("mesh", "length"), ("mesh", "height"), ("mesh", "origin"),
        ("mesh", "cells"), ("mesh", "shape"), ("mesh", "vertices"), ("mesh", "path"),
        ("material", "young"), ("material", "poisson"), ("material", "density"),
        ("time", "dt"), ("time", "duration"), ("time", "output_every"), ("time", "usd_fps"),
        ("gravity", "acceleration"), ("fixed",), ("traction",), ("initial", "velocity"),
        ("initial", "stretch"), ("probe", "point")]
magnitudes = st.sampled_from([0.0, -0.0, 1e-320, 1e-50, 1e-20, 1e-3, 1.0, 7.5, 1e8, 1e20, 1e39,
                              1e300, -1e300, math.inf, -math.inf, math.nan])
hostile_strings = st.sampled_from(["..", ".", "", "a/b", "../x", "x" * 300, "float32", "mixed",
                                   "float64", "auto", "left", "right", "boundary",
                                   "/dev/zero", "\n", "é", "triangles", "rectangle"])
leaves = st.one_of(magnitudes, hostile_strings, st.booleans(),
                   st.integers(-3, 5), st.sampled_from([10**30, -10**30, 2**63]))
hostile_values = st.recursive(leaves, lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.dictionaries(st.sampled_from(["side", "value", "x", "0"]),
                                                 inner, max_size=2)), max_leaves=6)
PLAUSIBLE = {
    ("name",): ["beam", "b-1.x"], ("precision",): ["float32", "mixed", "float64"],
    ("mesh", "length"): [2.0, 3.0, 1.0], ("mesh", "height"): [1.0, 0.5],
    ("mesh", "origin"): [[0.0, 0.0], [1.0, -0.5]], ("mesh", "cells"): [[3, 2], [2, 2], [4, 1]],
    ("mesh", "shape"): ["rectangle"], ("mesh", "vertices"): [[[0, 0], [2, 0], [2, 1]]],
    ("mesh", "path"): ["missing.msh"],
    ("material", "young"): [1e5, 2e5, 1e9, 5e4], ("material", "poisson"): [0.3, 0.45, -0.2],
    ("material", "density"): [100.0, 50.0, 1000.0], ("time", "dt"): [1e-3, 5e-4, "auto"],
    ("time", "duration"): [0.004, 0.01, 0.002], ("time", "output_every"): [1, 2, 3],
    ("time", "usd_fps"): [30.0, 500.0], ("gravity", "acceleration"): [[0.0, -9.81], [1.0, 0.0]],
    ("fixed",): [[{"side": "left"}], [{"side": "bottom"}], []],
    ("traction",): [[{"side": "right", "value": [0.0, -50.0]}],
                    [{"side": "top", "value": [10.0, 0.0], "stop": 0.002}]],
    ("initial", "velocity"): [[0.0, 0.0], [0.5, 0.0]],
    ("initial", "stretch"): [[1.1, 1.0], [0.9, 1.0]],
    ("probe", "point"): [[2.0, 0.5], [1.0, 0.5], [9.0, 9.0]]}


def _value_for(key):
    """A value for ``key``: mostly one that fits it, else a hostile one."""
    fits = st.sampled_from(PLAUSIBLE.get(key, [1.0]))
    return st.tuples(st.just(key), st.one_of(fits, fits, fits, hostile_values))


edit = st.sampled_from(KEYS).flatmap(_value_for)
scene_values = st.one_of(st.sampled_from([v for vs in PLAUSIBLE.values() for v in vs]),
                         hostile_values)
override_text = st.one_of(
    edit.map(lambda kv: f"{'.'.join(kv[0])}={_toml_value(kv[1])}"),
    st.sampled_from(["traction.0.side=right", "fixed.3.side=left", "material.young=1e5\nx=1",
                     "=", "a..b=1", "mesh.cells=" + "[" * 50 + "]" * 50, "name=..",
                     "k." * 40 + "k=1", "time.dt=\"auto\"", "precision=float32",
                     "time.dt=0.05", "material.young=1e9", "initial.stretch=[0.4,1.0]"]))
FOLDER_STATES = ["absent", "absent", "empty", "previous_run", "stale_lock", "partial_litter",
                 "a_file"]


def _prepare(state, out, previous):
    if state == "empty":
        out.mkdir()
    elif state == "previous_run":
        shutil.copytree(previous, out)
    elif state == "stale_lock":
        out.mkdir()
        (out / ".warp-fvm.lock").write_text('{"pid": 999999999, "host": "elsewhere"}')
    elif state == "partial_litter":
        out.mkdir()
        (out / ".run.json.partial").write_text("{")
        (out / "series.csv.partial").write_text("step,time\n0,0")
    elif state == "a_file":
        out.write_text("not a folder")


def _outside(root, out):
    """Every file and folder under ``root`` outside the run folder ``out``."""
    return sorted(str(p) for p in root.rglob("*") if out not in p.parents and p != out)


@pytest.fixture(scope="module")
def previous(tmp_path_factory):
    folder = tmp_path_factory.mktemp("previous") / "run"
    assert main(["run", "free_compressed", "--out", str(folder), "--quiet", "--no-plot",
                 "--checkpoint-every", "1", "--set", "time.duration=0.02"]) == 0
    return folder


@settings(max_examples=200, deadline=None, suppress_health_check=list(HealthCheck))
@given(edits=st.lists(edit, max_size=3),
       overrides=st.lists(override_text, max_size=2),
       flags=st.lists(st.sampled_from([["--vtk"], ["--no-usd"], ["--overwrite"],
                                       ["--checkpoint-every", "1"], ["--usd-thickness", "0.1"],
                                       ["--usd-fps", "1e-300"], ["--usd-color", "det_f"],
                                       ["--set", "time.dt=0.08", "--set", "time.duration=2"]]),
                      max_size=3),
       state=st.sampled_from(FOLDER_STATES),
       raw=st.one_of(st.none(), st.none(), st.none(), st.binary(max_size=64)),
       resume=st.booleans())
def test_property_hostile_input_is_refused_cleanly(edits, overrides, flags, state, raw, resume,
                                                   previous, tmp_path_factory, capfd,
                                                   monkeypatch):
    from warp_fvm.io import scene as scene_module

    monkeypatch.setattr(scene_module, "MAX_STEPS", 4000)  # hostile but valid runs stay short
    root = tmp_path_factory.mktemp("hostile")
    monkeypatch.chdir(root)
    data = json.loads(json.dumps(BASE))
    for key, value in edits:
        node = data
        for part in key[:-1]:
            node = node.setdefault(part, {}) if isinstance(node.get(part, {}), dict) else {}
        node[key[-1]] = value
    scene = root / "scene.toml"
    scene.write_bytes(raw if raw is not None else to_toml(data).encode("utf-8", "replace"))
    out = root / "run"
    _prepare(state, out, previous)
    before = _outside(root, out)
    argv = ["run", str(scene), "--out", str(out), "--quiet", "--no-plot"]
    argv += [x for o in overrides for x in ("--set", o)] + [x for f in flags for x in f]
    code = main(argv)
    lines = _contract(capfd, code)
    assert code in (0, 2, 3), lines
    event(f"exit {code}")
    if code == 2 and state == "absent":
        assert not out.exists(), lines  # nothing written
    if resume and out.is_dir():
        code = main(["resume", str(out), "--quiet"])
        _contract(capfd, code)
        assert code in (0, 2, 3)
    assert _outside(root, out) == before
    if state != "stale_lock" or code in (0, 3):  # (refused input leaves that lock alone)
        assert not (out / ".warp-fvm.lock").exists()
