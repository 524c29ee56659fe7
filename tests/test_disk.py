"""Write errors: a full disk (a small tmpfs where one can be mounted), a read-only file system
and I/O errors (injected into the writers) end the run with exit 4 and one line naming the file,
no partial file left, every frame before kept; the run resumes once there is room."""

import errno
import os
import subprocess
from contextlib import contextmanager

import pytest

from conftest import one_error_line
from warp_fvm.cli import main

RUN = ["cantilever_gravity", "--quiet", "--no-plot", "--checkpoint-every", "4",
       "--set", "time.duration=3.0", "--set", "time.output_every=20"]


@contextmanager
def tmpfs(path, size):
    path.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                      capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here (needs root): the injected errors below stand in")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)




def _litter(folder):
    return sorted(p.name for p in folder.rglob("*") if p.name.startswith(".")
                  or p.name.endswith(".partial"))


@pytest.mark.parametrize("vtk", [False, True], ids=["usd", "usd+vtk"])
def test_a_full_disk_ends_with_exit_4_and_resumes_once_there_is_room(vtk, tmp_path, capfd):
    ref = tmp_path / "ref"
    extra = ["--vtk"] if vtk else []
    assert main(["run", *RUN, "--out", str(ref), *extra]) == 0
    with tmpfs(tmp_path / "fs", "160k") as fs:
        out = fs / "o"
        assert main(["run", *RUN, "--out", str(out), *extra]) == 4
        line = one_error_line(capfd)
        assert line.startswith(f"error: {out}/") and ": cannot write: No space left on device " \
            "(the run stopped at step " in line, line
        assert _litter(out) == [] and (out / "series.csv").exists()
        rows = (out / "series.csv").read_text().splitlines()
        assert rows[0].startswith("step,") and all(r.count(",") == rows[0].count(",")
                                                   for r in rows)
        subprocess.run(["mount", "-o", "remount,size=64m", str(fs)], check=True)
        assert main(["resume", str(out), "--quiet"]) == 0
        assert (out / "series.csv").read_bytes() == (ref / "series.csv").read_bytes()
        if vtk:
            assert (out / "cantilever_gravity.pvd").read_bytes() == \
                (ref / "cantilever_gravity.pvd").read_bytes()
        assert _litter(out) == []


class _Failing:
    """Stands in for ``open`` in a writer module: raises ``OSError(code)`` once ``after``
    files matching ``match`` were opened."""

    def __init__(self, code, match, after=0):
        self.code, self.match, self.after = code, match, after

    def __call__(self, file, *args, **kwargs):
        if self.match in os.fspath(file):
            if self.after <= 0:
                raise OSError(self.code, os.strerror(self.code), os.fspath(file))
            self.after -= 1
        return open(file, *args, **kwargs)


@pytest.mark.parametrize("code, match, after", [
    (errno.ENOSPC, ".frame_", 5),          # a VTU file, on the background writer
    (errno.EIO, ".checkpoint.npz", 2),     # the third checkpoint
    (errno.EROFS, ".cantilever_gravity.pvd", 1),  # the .pvd index
])
def test_injected_write_errors_end_with_exit_4(code, match, after, tmp_path, capfd,
                                               monkeypatch):
    from warp_fvm.io import safefile

    monkeypatch.setattr(safefile, "open", _Failing(code, match, after), raising=False)
    out = tmp_path / "o"
    assert main(["run", *RUN, "--out", str(out), "--vtk"]) == 4
    line = one_error_line(capfd)
    assert line.startswith(f"error: {out}/") and f"cannot write: {os.strerror(code)} " in line
    assert _litter(out) == [] and (out / "series.csv").exists()


def test_a_series_write_error_cuts_back_to_whole_rows(tmp_path, capfd, monkeypatch):
    """A short write (the disk filling up in the middle of a row): series.csv keeps its whole
    rows only, and the run ends with exit 4."""
    from warp_fvm.io import series

    real, calls = os.write, {"n": 0}

    def short(fd, data):
        calls["n"] += 1
        return real(fd, data[: len(data) // 2]) if calls["n"] == 7 else real(fd, data)

    monkeypatch.setattr(series, "_write", short)
    out = tmp_path / "o"
    assert main(["run", *RUN, "--out", str(out)]) == 4
    assert "series.csv.partial: cannot write: No space left on device" in one_error_line(capfd)
    rows = (out / "series.csv").read_text().split("\n")
    assert rows[-1] == "" and len(rows) == 1 + 6 + 1  # header, 6 whole rows, final newline
