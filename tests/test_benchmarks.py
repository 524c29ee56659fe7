"""The benchmark harness (benchmarks/harness.py) and the scripts' imports: no circle between
scripts, and every script writes its results through the harness (its header) rather than its
own writer. Timings themselves are never asserted: only how often the loop calls a batch."""

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

from conftest import ROOT

BENCH = ROOT / "benchmarks"
sys.path.insert(0, str(BENCH))
import harness  # noqa: E402

SCRIPTS = sorted(p for folder in (BENCH, BENCH / "validation", BENCH / "validation" / "reference")
                 for p in folder.glob("*.py"))
OWN_WRITERS = {"csv", "platform", "datetime"}  # what only the harness may import
HEADER_KEYS = {"device", "device_name", "cpu", "cores", "warp", "numpy", "python", "commit",
               "date"}


def imports(path: Path) -> set[str]:
    """Top-level module names that ``path`` imports anywhere (functions included)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
    return out


def is_script(path: Path) -> bool:
    return 'if __name__ == "__main__":' in path.read_text()


def cycle(graph: dict) -> list[str] | None:
    """A circle of the directed graph {node: successors}, or None."""
    state = {}

    def visit(node, path):
        state[node] = "open"
        for nxt in graph[node]:
            if state.get(nxt) == "open":
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (found := visit(nxt, path + [nxt])):
                return found
        state[node] = "done"
        return None

    return next((c for n in graph if n not in state and (c := visit(n, [n]))), None)


def test_no_import_circle_between_benchmark_scripts():
    local = {p.stem for p in SCRIPTS}
    graph = {p.stem: sorted(imports(p) & local - {p.stem}) for p in SCRIPTS}
    assert graph["pareto"] and graph["pareto_report"]  # the check sees the imports
    assert cycle(graph) is None, cycle(graph)
    assert cycle({"a": ["b"], "b": ["c"], "c": ["a"]}) == ["a", "b", "c", "a"]


def test_every_script_uses_the_harness_and_no_writer_of_its_own():
    scripts = [p for p in SCRIPTS if is_script(p)]
    assert len(scripts) >= 20
    for path in scripts:
        if path.stem != "harness":
            assert "harness" in imports(path), f"{path.name} does not import the harness"
    for path in SCRIPTS:
        if path.stem != "harness":
            assert not imports(path) & OWN_WRITERS, f"{path.name}: {imports(path) & OWN_WRITERS}"


def test_time_batches_warms_up_and_takes_turns():
    calls = []
    batches = {"a": lambda: calls.append("a"), "b": lambda: calls.append("b")}
    times = harness.time_batches(batches, 3, warmup=2)
    assert calls == ["a", "a", "b", "b"] + ["a", "b"] * 3
    assert set(times) == {"a", "b"} and all(t >= 0 for t in times.values())
    calls.clear()
    harness.time_batch(lambda: calls.append(1), 0, warmup=0)
    assert calls == [1]  # at least one timed call


def test_table_matches_the_hand_written_format():
    table = harness.rate_table()
    assert table.header() == (f"{'cells':>10} {'triangles':>10} {'us/step':>10} "
                              f"{'steps/s':>12} {'tri-steps/s':>12}")
    per_step, tris = 2.5e-6, 112
    assert table.row("14x4", tris, *harness.rate_cells(per_step, tris)) == (
        f"{'14x4':>10} {tris:>10} {per_step * 1e6:>10.2f} {1 / per_step:>12,.0f} "
        f"{tris / per_step:>12.3g}")
    keyed = harness.Table(("a", -4, ""), ("b", 3, "d"))
    assert keyed.row("x", 7) == "x      7" and keyed.keys() == ["a", "b"]
    assert keyed.line({"b": 7, "a": "x", "c": "not a column"}) == "x      7"


def test_results_files_carry_the_header(tmp_path):
    rows = [dict(a=1, b="x", c=0.5), dict(a=2, b="y", c=1.5)]
    path = harness.write_csv(tmp_path / "sub" / "t.csv", rows)
    lines = path.read_text().splitlines()
    keys = {line[2:].split(":")[0] for line in lines if line.startswith("# ")}
    assert keys >= HEADER_KEYS
    assert harness.read_csv(path) == [dict(a="1", b="x", c="0.5"), dict(a="2", b="y", c="1.5")]
    harness.write_csv(path, rows, ("c", "a"))
    assert [x for x in path.read_text().splitlines() if not x.startswith("#")] == [
        "c,a", "0.5,1", "1.5,2"]
    j = harness.write_json(tmp_path / "t.json", {"k": [1, 2]})
    assert harness.read_json(j) == {"k": [1, 2]}
    assert set(json.loads(j.read_text())["header"]) >= HEADER_KEYS
    t = harness.write_text(tmp_path / "t.txt", "table\n")
    assert t.read_text().endswith("table\n") and t.read_text().startswith("# device: cpu")
    assert harness.result_path("x", "cpu", "png") == BENCH / "results" / "x_cpu.png"


def test_a_named_commit_stands_for_a_tree_without_its_history():
    """WARP_FVM_COMMIT (set where the tree is a copy whose .git is stale) is the header's commit;
    unset, the commit is git's."""
    code = "import harness; print('commit=' + harness.header()['commit'])"
    run = [sys.executable, "-c", code]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(BENCH), str(ROOT)]))
    named = subprocess.run(run, env=dict(env, WARP_FVM_COMMIT="0123abcd"), capture_output=True,
                           text=True, check=True, cwd=BENCH).stdout.split("commit=")[-1].strip()
    env.pop("WARP_FVM_COMMIT", None)
    plain = subprocess.run(run, env=env, capture_output=True, text=True, check=True,
                           cwd=BENCH).stdout.split("commit=")[-1].strip()
    assert named == "0123abcd" and plain != "0123abcd"


def test_sizes_and_options():
    assert harness.parse_sizes("14x4,50x12") == [("14x4", 14, 4), ("50x12", 50, 12)]
    a = harness.parser("doc", csv_file="x").parse_args(["--device", "cuda"])
    assert a.device == "cuda" and harness.csv_path(a, "cpu") == BENCH / "results" / "x_cpu.csv"
    a = harness.parser("doc", csv_file="x").parse_args(["--csv", "y.csv"])
    assert harness.csv_path(a, "cpu") == Path("y.csv")
    # --out defaults name the repository's folders wherever the script is started from
    assert harness.parser("doc", out="docs").parse_args([]).out == ROOT / "docs" == harness.DOCS
    assert harness.parser("doc", out=harness.RESULTS).parse_args([]).out == BENCH / "results"


def test_gpu_driver_records_a_hang_and_a_failure_and_goes_on(tmp_path):
    """benchmarks/cuda_all.py on the CPU with tiny sizes: an item made to hang is killed by the
    watchdog and an item made to raise is recorded, each as a failed row naming its figure,
    mesh and variant; the other items and the next figure still run."""

    out = tmp_path / "cuda"
    proc = subprocess.run(
        [sys.executable, str(BENCH / "cuda_all.py"), "--device", "cpu", "--quick", "--only",
         "step_rate,precision", "--item-timeout", "10", "--fault", "step_rate:1:hang",
         "--out", str(out)], capture_output=True, text=True, timeout=600,
        env=dict(__import__("os").environ, PYTHONPATH=str(ROOT)))
    assert proc.returncode == 1, proc.stderr[-2000:]  # some item failed
    steps = harness.read_csv(out / "step_rate_cpu.csv")
    failed = [r for r in steps if r["status"] == "failed"]
    assert [(r["figure"], r["cells"], r["variant"]) for r in failed] == [
        ("step_rate", "6x2", "resident")]
    assert failed[0]["error"].startswith("hang: no result after")
    assert sum(r["status"] == "ok" for r in steps) == 3  # the items after the hang ran
    prec = harness.read_csv(out / "precision_cpu.csv")
    assert len(prec) == 6 and all(float(r["us_per_step"]) > 0 for r in prec)
    assert "step_rate  6x2        resident           failed" in proc.stdout


def _results_files():
    return sorted(p for p in list((BENCH / "results").rglob("*.csv")) + list(
        (BENCH / "validation").rglob("*.csv")) + list((ROOT / "docs").glob("*.csv")) + list(
        (ROOT / "docs").glob("*.json")))


def test_every_results_file_names_its_machine_warp_commit_and_date():
    """Each CSV/JSON of results (benchmarks/results/, benchmarks/validation/ with the stored P2
    reference series, docs/) carries the harness header."""
    missing = []
    for path in _results_files():
        if path.suffix == ".json":
            keys = set(json.loads(path.read_text()).get("header", {}))
        else:
            with open(path) as f:
                keys = {line[2:].split(":", 1)[0] for line in f
                        if line.startswith("# ") and ":" in line}
        if not {"device", "warp", "commit", "date"} <= keys:
            missing.append(path.relative_to(ROOT).as_posix())
    assert not missing, f"results without device/warp/commit/date: {missing}"


def test_a_child_measures_its_own_peak_memory_not_its_parents():
    """output_cost's children report their own peak (VmHWM), not the parent's: ``ru_maxrss``
    survives exec, so a child of a large parent read the parent's peak as its own."""
    import pytest

    if not Path("/proc/self/status").exists():
        pytest.skip("needs /proc (Linux)")
    ballast = bytearray(256 * 1024 * 1024)
    ballast[::4096] = b"\x01" * len(ballast[::4096])  # touch every page: 256 MB resident
    code = "import output_cost; print(output_cost._peak_mb())"
    out = subprocess.run([sys.executable, "-c", code], cwd=BENCH, capture_output=True, text=True,
                         check=True, env={**__import__("os").environ, "PYTHONPATH": str(BENCH)})
    assert float(out.stdout.split()[-1]) < 128, out.stdout
    del ballast
