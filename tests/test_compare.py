"""Smoke test of the same-run table (benchmarks/compare.py) on the smallest mesh."""

import csv
import os
import subprocess
import sys

from conftest import ROOT


def test_compare_writes_table(tmp_path):
    out = tmp_path / "compare.csv"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    subprocess.run([sys.executable, str(ROOT / "benchmarks" / "compare.py"), "--sizes", "6x2",
                    "--steps", "4", "--repeats", "1", "--copy-mib", "1", "--peers", "numpy",
                    "--csv", str(out), "--png", str(tmp_path / "compare.png")],
                   env=env, check=True, capture_output=True)
    rows = list(csv.DictReader(out.open()))
    assert [r["impl"] for r in rows] == ["ours", "numpy", "floor"]
    assert all(float(r["seconds_per_step"]) > 0 for r in rows)
    assert float(rows[0]["ours_over_this"]) == 1.0
