"""The sweep folder under hostile conditions: its lock, a damaged or replaced sweep.json,
result.json and sweep.csv. Each case exits 2 with one line naming the file (never a hang or a
traceback), or, for a damaged result.json, runs that variant again."""

import json
import os
import shutil
import subprocess
import sys

import pytest

from conftest import ROOT
from warp_fvm.cli import main
from warp_fvm.io.layout import RunLock

ENV = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
SWEEP = ["sweep", "cantilever_traction", "--set", "material.young=[1e5,2e5,3e5]", "--set",
         "time.duration=0.02", "--no-usd", "--quiet"]
VARIANT = "cantilever_traction_{}"


def _lines(capfd):
    captured = capfd.readouterr()
    assert "Traceback" not in captured.err, captured.err
    return [ln for ln in captured.err.splitlines() if ln.strip()]


@pytest.fixture(scope="module")
def farmed(tmp_path_factory):
    """A finished farmed sweep of three variants (batches of one, in this process)."""
    out = tmp_path_factory.mktemp("farmed") / "s"
    assert main([*SWEEP, "--batch-size", "1", "--out", str(out)]) == 0
    return out


def _copy(farmed, tmp_path):
    out = tmp_path / "s"
    shutil.copytree(farmed, out)
    return out


@pytest.mark.parametrize("argv", [
    [*SWEEP, "--out", "{out}"],  # batched
    [*SWEEP, "--batch-size", "1", "--out", "{out}"],  # farmed, in this process
    [*SWEEP, "--one-by-one", "--out", "{out}"],
    ["run", "cantilever_gravity", "--out", "{out}", "--quiet", "--no-plot"],
])
def test_a_locked_sweep_folder_is_refused(argv, tmp_path, capfd):
    out = tmp_path / "s"
    with RunLock(out, "sweep"):
        code = main([a.format(out=out) for a in argv])
        lines = _lines(capfd)
        assert code == 2 and len(lines) == 1, lines
        assert f"{out}: is in use by another run (pid {os.getpid()} on host " in lines[0]
        assert "warp-fvm sweep since" in lines[0], lines[0]
    assert sorted(p.name for p in out.iterdir()) == [] if out.exists() else True


def test_resume_of_a_locked_sweep_folder_is_refused(farmed, tmp_path, capfd):
    out = _copy(farmed, tmp_path)
    before = (out / "sweep.csv").read_bytes()
    with RunLock(out, "sweep"):
        assert main(["sweep", "--resume", str(out), "--quiet"]) == 2
        assert "is in use by another run" in _lines(capfd)[0]
    assert (out / "sweep.csv").read_bytes() == before


PLANS = {
    "garbage": (b"garbage", "cannot read sweep.json: Expecting value"),
    "a_list": (b"[1, 2]", "cannot read sweep.json: not a JSON object"),
    "scene_a_number": ({"scene": 5}, "'scene' must be a str"),
    "overrides_a_string": ({"overrides": "material.young=1"}, "'overrides' must be a list"),
    "overrides_of_numbers": ({"overrides": [1, 2]}, "'overrides' must be a list of strings"),
    "variants_a_string": ({"variants": "3"}, "'variants' must be a int"),
    "usd_a_number": ({"usd": 1}, "'usd' must be a bool"),
    "batch_size_zero": ({"batch_size": 0}, "'batch_size' must be a whole number >= 1"),
    "not_utf8": (b"\xff\xfe{}", "cannot read sweep.json"),
    "deep": (b"[" * 100000, "cannot read sweep.json"),
}


@pytest.mark.parametrize("case", sorted(PLANS))
def test_a_damaged_sweep_json_is_refused_on_resume(case, farmed, tmp_path, capfd):
    out = _copy(farmed, tmp_path)
    edit, words = PLANS[case]
    path = out / "sweep.json"
    if isinstance(edit, dict):
        info = json.loads(path.read_text())
        info.update(edit)
        path.write_text(json.dumps(info))
    else:
        path.write_bytes(edit)
    before = (out / "sweep.csv").read_bytes()
    assert main(["sweep", "--resume", str(out), "--quiet"]) == 2
    lines = _lines(capfd)
    assert len(lines) == 1 and lines[0].startswith(f"error: {path}") and words in lines[0], lines
    assert (out / "sweep.csv").read_bytes() == before
    assert not (out / ".warp-fvm.lock").exists()


def _resume_in_a_process(out):
    return subprocess.run([sys.executable, "-m", "warp_fvm", "sweep", "--resume", str(out),
                           "--quiet"], env=ENV, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("name, words", [
    ("sweep.json", "the sweep.json is a FIFO (named pipe), not a regular file"),
    (f"{VARIANT.format(1)}/result.json", "the result.json is a FIFO (named pipe), not a regular file"),
    ("sweep.csv", "is not a regular file (a sweep writes its table here)"),
])
def test_a_fifo_in_the_sweep_folder_is_refused_without_hanging(name, words, farmed, tmp_path):
    out = _copy(farmed, tmp_path)
    (out / name).unlink()
    os.mkfifo(out / name)
    proc = _resume_in_a_process(out)  # (a hang would end in the timeout)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"error: {out / name}") and words in lines[0], lines[0]


def test_sweep_csv_a_directory_is_refused(farmed, tmp_path, capfd):
    out = _copy(farmed, tmp_path)
    (out / "sweep.csv").unlink()
    (out / "sweep.csv").mkdir()
    assert main(["sweep", "--resume", str(out), "--quiet"]) == 2
    assert "is not a regular file" in _lines(capfd)[0]


@pytest.mark.parametrize("damage", [b"garbage", b"[1]", b'{"status": "running"}'])
def test_a_damaged_result_json_runs_its_variant_again(damage, farmed, tmp_path, capfd):
    out = _copy(farmed, tmp_path)
    series = (out / VARIANT.format(1) / "series.csv").read_bytes()
    (out / VARIANT.format(1) / "result.json").write_bytes(damage)
    (out / VARIANT.format(1) / "series.csv").unlink()
    assert main(["sweep", "--resume", str(out), "--quiet"]) == 0
    assert _lines(capfd) == []
    assert json.loads((out / VARIANT.format(1) / "result.json").read_text())["status"] == "done"
    assert (out / VARIANT.format(1) / "series.csv").read_bytes() == series
    assert (out / "sweep.csv").read_bytes() == (farmed / "sweep.csv").read_bytes()


KILL_SWEEP = ["sweep", "cantilever_traction", "--set", "material.young=[1e5,1.5e5,2e5,2.5e5]",
              "--set", "time.duration=4", "--batch-size", "1", "--quiet"]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "s"
    assert main([*KILL_SWEEP, "--out", str(out)]) == 0
    return out


def _files(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name not in ("run.json", "sweep.json")}


def test_a_farmed_sweep_killed_mid_variant_resumes_to_the_same_files(uninterrupted, tmp_path,
                                                                      capfd):
    """SIGKILL while the second variant runs (the first has its result.json): --resume takes
    the stale lock over and every series.csv, USD stage and clip and sweep.csv equals the
    uninterrupted sweep's byte for byte (run.json and sweep.json name their folder)."""
    import signal
    import time

    out = tmp_path / "s"
    proc = subprocess.Popen([sys.executable, "-m", "warp_fvm", *KILL_SWEEP, "--out", str(out)],
                            env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    first = out / VARIANT.format(0) / "result.json"
    deadline = time.time() + 120
    while not first.exists():
        assert proc.poll() is None and time.time() < deadline, proc.stderr.read()
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    assert not (out / VARIANT.format(3) / "result.json").exists()  # killed before the end
    assert main(["sweep", "--resume", str(out), "--quiet"]) == 0
    lines = _lines(capfd)
    assert len(lines) == 1 and lines[0].startswith("warning: ") and "taking over the lock" in \
        lines[0], lines
    assert _files(out) == _files(uninterrupted)


def test_a_rerun_variant_leaves_no_partial_file_of_the_killed_attempt(farmed, tmp_path, capfd):
    """A variant without result.json runs again; the partial files its killed attempt left
    (OpenUSD's ``.NAME.partial.XXXXXX``, a series' ``.series.csv.partial.partial``) go."""
    out = _copy(farmed, tmp_path)
    folder = out / VARIANT.format(1)
    (folder / "result.json").unlink()
    litter = [folder / f".{VARIANT.format(1)}.partial.l2sYoU",
              folder / ".series.csv.partial.partial"]
    for p in litter:
        p.write_bytes(b"")
    assert main(["sweep", "--resume", str(out), "--quiet"]) == 0
    assert _lines(capfd) == []
    assert not any(p.exists() for p in litter)
    assert _files(out) == _files(farmed)
