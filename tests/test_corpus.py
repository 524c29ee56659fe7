"""Bad-input corpus: every file in tests/corpus must exit 2 with one clean line.

Each corpus file starts with ``# expect: TEXT``; the error line must contain TEXT and the file's
path, there is no traceback, and no output folder is created.
"""

from pathlib import Path

import pytest

from warp_fvm.cli import main

CORPUS = Path(__file__).resolve().parent / "corpus"
FILES = sorted(CORPUS.glob("*.toml"))


def test_corpus_is_large_enough():
    assert len(FILES) >= 30


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_bad_input(path, tmp_path, capfd):
    expect = path.read_bytes().decode("utf-8", "replace").splitlines()[0]
    assert expect.startswith("# expect: ")
    expect = expect[len("# expect: "):]
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out)])
    captured = capfd.readouterr()
    lines = [ln for ln in captured.err.splitlines() if ln.strip()]
    assert code == 2, captured
    assert len(lines) == 1 and captured.out == "", captured
    assert lines[0].startswith(f"error: {path}") and expect in lines[0], lines[0]
    assert "Traceback" not in captured.err
    assert not out.exists()
