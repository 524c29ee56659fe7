"""The benchmark scripts' shared pieces (benchmarks/common.py): timing loop, table, CSV, options.
Timings themselves are never asserted: only how often the loop calls a batch."""

import csv
import sys

from conftest import ROOT

sys.path.insert(0, str(ROOT / "benchmarks"))
import common  # noqa: E402


def test_time_batches_warms_up_and_takes_turns():
    calls = []
    batches = {"a": lambda: calls.append("a"), "b": lambda: calls.append("b")}
    times = common.time_batches(batches, 3, warmup=2)
    assert calls == ["a", "a", "b", "b"] + ["a", "b"] * 3
    assert set(times) == {"a", "b"} and all(t >= 0 for t in times.values())
    calls.clear()
    common.time_batch(lambda: calls.append(1), 0, warmup=0)
    assert calls == [1]  # at least one timed call


def test_table_matches_the_hand_written_format():
    table = common.rate_table()
    assert table.header() == (f"{'cells':>10} {'triangles':>10} {'us/step':>10} "
                              f"{'steps/s':>12} {'tri-steps/s':>12}")
    per_step, tris = 2.5e-6, 112
    assert table.row("14x4", tris, *common.rate_cells(per_step, tris)) == (
        f"{'14x4':>10} {tris:>10} {per_step * 1e6:>10.2f} {1 / per_step:>12,.0f} "
        f"{tris / per_step:>12.3g}")


def test_write_csv_and_sizes(tmp_path):
    rows = [dict(a=1, b="x", c=0.5), dict(a=2, b="y", c=1.5)]
    path = common.write_csv(tmp_path / "sub" / "t.csv", rows)
    assert list(csv.DictReader(path.open())) == [dict(a="1", b="x", c="0.5"),
                                                 dict(a="2", b="y", c="1.5")]
    common.write_csv(path, rows, ("c", "a"))
    assert path.read_text().splitlines() == ["c,a", "0.5,1", "1.5,2"]
    assert common.parse_sizes("14x4,50x12") == [("14x4", 14, 4), ("50x12", 50, 12)]
    a = common.parser("doc", csv_file="x.csv").parse_args(["--device", "cuda"])
    assert a.device == "cuda" and a.csv.name == "x.csv"
