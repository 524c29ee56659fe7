"""Crash consistency: a run killed with SIGKILL at a random moment, then resumed (and killed and
resumed again), ends with series.csv, the USD stage, the .pvd index and the VTU files equal to
those of an uninterrupted run, bit for bit on the CPU; signals at any moment (start-up, twice in
a row) end with exit 130 and one message; the folder is left without lock or partial files.
"""

import os
import random
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from conftest import ROOT

# Small USD chunks, frequent flushes and checkpoints every 7 frames (so that they fall inside
# chunks): every kind of write is under way at some moment of a run of ~1 s.
OVERRIDES = ["time.duration=5.0", "time.output_every=20"]
DRIVER = textwrap.dedent("""
    import sys
    import warp_fvm
    from warp_fvm import OutputOptions, RunControl, load_scene, resume_run, run_scene
    warp_fvm.quiet()
    what, out = sys.argv[1], sys.argv[2]
    if what == "run":
        scene = load_scene("cantilever_gravity", %r)
        run_scene(scene, "cpu", out, outputs=OutputOptions(
            vtk=True, plot=False, usd_chunk_frames=5, flush_seconds=0.05),
            control=RunControl(checkpoint_every=7))
    else:
        resume_run(out, "cpu")
""" % OVERRIDES)
ENV = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")


def _start(what, out):
    return subprocess.Popen([sys.executable, "-c", DRIVER, what, str(out)], env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _kill_later(proc, out, delay=0.0, rows=None):
    """SIGKILL ``proc`` once series.csv.partial has ``rows`` lines (when given), then
    ``delay`` seconds later."""
    partial, deadline = out / "series.csv.partial", time.time() + 60
    while rows is not None and proc.poll() is None:
        assert time.time() < deadline
        try:
            if partial.read_bytes().count(b"\n") > rows:
                break
        except FileNotFoundError:
            pass
        time.sleep(0.003)
    time.sleep(delay)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)


def _finish(out):
    """What a user does after a kill: resume, or run again when no run.json was written."""
    what = "resume" if (out / "run.json").exists() else "run"
    proc = subprocess.run([sys.executable, "-c", DRIVER, what, str(out)], env=ENV,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    return proc.stderr


def _flat(path):
    from pxr import Usd

    flat = Usd.Stage.Open(str(path)).Flatten()
    flat.documentation = ""  # (it names the file flattened)
    return flat.ExportToString()


def _same_outputs(ref, out):
    """Every output of ``out`` equals that of ``ref`` byte for byte (the USD stage also
    flattened: its composed frames), and nothing else is left in ``out``."""
    assert (out / "series.csv").read_bytes() == (ref / "series.csv").read_bytes()
    assert (out / "cantilever_gravity.pvd").read_bytes() == \
        (ref / "cantilever_gravity.pvd").read_bytes()
    frames = sorted(os.listdir(ref / "vtk"))
    assert sorted(os.listdir(out / "vtk")) == frames
    for name in frames:
        assert (out / "vtk" / name).read_bytes() == (ref / "vtk" / name).read_bytes(), name
    clips = sorted(os.listdir(ref / "cantilever_gravity_clips"))
    assert sorted(os.listdir(out / "cantilever_gravity_clips")) == clips
    for name in clips:
        assert (out / "cantilever_gravity_clips" / name).read_bytes() == \
            (ref / "cantilever_gravity_clips" / name).read_bytes(), name
    assert (out / "cantilever_gravity.usd").read_bytes() == \
        (ref / "cantilever_gravity.usd").read_bytes()
    assert _flat(out / "cantilever_gravity.usd") == _flat(ref / "cantilever_gravity.usd")
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in ref.iterdir())


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    ref = tmp_path_factory.mktemp("crash") / "ref"
    proc = subprocess.run([sys.executable, "-c", DRIVER, "run", str(ref)], env=ENV,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return ref


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_sigkill_at_a_random_moment_then_resume_equals_uninterrupted(seed, reference,
                                                                     tmp_path):
    rng = random.Random(seed)
    out = tmp_path / "run"
    _kill_later(_start("run", out), out, rng.uniform(0.0, 0.02), rows=rng.randint(1, 240))
    if seed == 4:  # the resume is killed too
        _kill_later(_start("resume", out), out, rng.uniform(0.3, 1.5))
    _finish(out)
    _same_outputs(reference, out)


def test_sigkill_during_start_up_then_run_again(reference, tmp_path):
    """Killed as soon as its folder exists (the lock, run.json under way): running again takes
    the lock over with a warning (or resumes, if run.json made it)."""
    out = tmp_path / "run"
    proc = _start("run", out)
    while not out.exists() and proc.poll() is None:
        time.sleep(0.002)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    err = _finish(out)
    if (out / ".warp-fvm.lock").exists():
        raise AssertionError("the lock stayed")
    assert "Traceback" not in err
    _same_outputs(reference, out)


def _cli(out, *extra):
    cmd = [sys.executable, "-m", "warp_fvm", "run", "cantilever_gravity", "--out", str(out),
           "--quiet", "--vtk", "--no-plot", "--checkpoint-every", "7",
           *[x for o in OVERRIDES for x in ("--set", o)], *extra]
    return subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _ours(stderr):
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert all(ln.startswith(("error: ", "warning: ", "info: ", "interrupted ")) for ln in lines), \
        stderr
    return lines


def _catches_sigterm(pid):
    """Whether the process has a handler for SIGTERM (/proc/PID/status, SigCgt): warp-fvm's
    own, installed as it starts (the interpreter's start-up before it is the one window left
    to the default action; on a loaded machine it lasts longer than the few milliseconds it
    takes otherwise)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            mask = next(int(ln.split()[1], 16) for ln in f if ln.startswith("SigCgt:"))
    except (OSError, StopIteration):
        return False
    return bool(mask & (1 << (signal.SIGTERM - 1)))


@pytest.mark.parametrize("sig, delay", [(signal.SIGTERM, 0.0), (signal.SIGINT, 0.2),
                                        (signal.SIGTERM, 0.7)])
def test_signal_during_start_up_exits_130_with_a_message(sig, delay, tmp_path):
    out = tmp_path / "run"
    proc = _cli(out)
    deadline = time.time() + 30
    while not _catches_sigterm(proc.pid) and proc.poll() is None:
        assert time.time() < deadline
        time.sleep(0.001)
    time.sleep(delay)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    lines = _ours(err)
    assert lines and lines[-1].startswith("interrupted (" + sig.name), err
    assert not list(out.glob(".*")) if out.exists() else True  # no lock, no partial file
    if "before the run started" in lines[-1]:
        assert not out.exists() or not os.listdir(out), os.listdir(out)  # nothing written


FOREIGN_CODE_DRIVER = textwrap.dedent("""
    import ctypes, runpy, sys
    from warp_fvm.sim import runner

    run = ctypes.pythonapi.PyRun_String
    run.restype, run.argtypes = ctypes.py_object, [ctypes.c_char_p, ctypes.c_int,
                                                   ctypes.py_object, ctypes.py_object]

    def simulation(*args, **kwargs):  # a signal lands in code that C runs (PyRun_String)
        run(b"import os, signal, time\\nos.kill(os.getpid(), signal.SIGTERM)\\n"
            b"for _ in range(2000): time.sleep(0.001)", 257, {}, {})

    runner._simulation = simulation
    sys.argv[0] = "warp-fvm"
    runpy.run_module("warp_fvm", run_name="__main__")
""")


def test_a_signal_inside_code_that_c_runs_still_exits_130(tmp_path):
    """Under ``python -m``, CPython ends a process by SIGINT once a KeyboardInterrupt has left a
    ``PyRun_*`` frame, whatever ``sys.exit`` says (seen in CI as −2 for a SIGTERM at start-up):
    the command line exits with 130 all the same."""
    (tmp_path / "drive_foreign.py").write_text(FOREIGN_CODE_DRIVER)
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "drive_foreign", "run", "cantilever_gravity",
                           "--out", str(out), "--quiet", "--no-plot"], cwd=tmp_path,
                          env=dict(ENV, PYTHONPATH=f"{ROOT}{os.pathsep}{tmp_path}"),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 130, (proc.returncode, proc.stderr)
    assert _ours(proc.stderr)[-1].startswith("interrupted (SIGTERM) before the run started")


@pytest.fixture(scope="module")
def reference_cli(tmp_path_factory):
    ref = tmp_path_factory.mktemp("crash") / "ref_cli"
    proc = _cli(ref)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    return ref


def test_two_signals_a_few_ms_apart_keep_every_output_whole(reference_cli, tmp_path):
    """The second signal stops the run at once, but never inside a frame's record or the
    closing: the USD stage is renamed into place and resume completes the run exactly."""
    out = tmp_path / "run"
    proc = _cli(out)
    partial, deadline = out / "series.csv.partial", time.time() + 60
    while proc.poll() is None:  # a few frames into the run (of 250)
        assert time.time() < deadline
        if partial.exists() and partial.read_bytes().count(b"\n") > 5:
            break
        time.sleep(0.003)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.002)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert _ours(err)[-1].startswith("interrupted (SIGINT) at step"), err
    assert (out / "series.csv").exists() and (out / "cantilever_gravity.usd").exists()
    assert not list(out.glob(".*")) and not (out / "series.csv.partial").exists()
    _finish(out)
    _same_outputs(reference_cli, out)
