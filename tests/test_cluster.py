"""Farmed sweeps (``warp-fvm sweep --cluster/--workers/--batch-size/--resume``) on a local Dask
cluster of 2 CPU worker processes: each variant's series.csv is bit for bit that of the variant
run alone, whatever the batching; a killed worker, a task that raises, a variant that fails
physically and an interrupted client each lose nothing but what they must."""

import csv
import io
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from conftest import ROOT, SCENES
from warp_fvm import load_scene
from warp_fvm.core.diagnostics import SERIES_COLUMNS
from warp_fvm.cli import main
from warp_fvm.cli.sweep import FarmProgress
from warp_fvm.sim.farm import Progress, auto_batch_size
from warp_fvm.sim.sweep_plan import SweepPlan
from warp_fvm.sim.runner import OutputOptions, run_scene

pytest.importorskip("distributed")
from warp_fvm.sim.cluster import connect, run_on_cluster  # noqa: E402

TRACTION = str(SCENES / "cantilever_traction.toml")
YOUNG = "[1e5,1.2e5,1.4e5,1.6e5,1.8e5,2e5,2.2e5,2.4e5]"
POISSON = "[0.2,0.25,0.3,0.35,0.4,0.42,0.44,0.45]"
SWEEP = ["time.duration=0.05", f"material.young={YOUNG}", f"material.poisson={POISSON}"]  # 64


@pytest.fixture(scope="module")
def farm():
    with connect(workers=2) as f:
        yield f


@pytest.fixture(scope="module")
def singles(tmp_path_factory, cpu):
    """series.csv of each of the 64 variants run alone (run_scene), by variant index."""
    out = tmp_path_factory.mktemp("singles")
    texts = []
    for i, (scene, overrides) in enumerate(SweepPlan.create(TRACTION, SWEEP, out).variants):
        alone = load_scene(TRACTION, overrides)
        run_scene(alone, cpu, out / str(i), outputs=OutputOptions(usd=False, plot=False))
        texts.append((out / str(i) / "series.csv").read_text())
    return texts


def series(out, i, name="cantilever_traction"):
    return (out / f"{name}_{i}" / "series.csv").read_text()


def table(out):
    return list(csv.DictReader(open(out / "sweep.csv")))


def cli(out, *args):
    return main(["sweep", *args, "--out", str(out), "--quiet", "--no-usd"])


def test_64_variants_on_2_workers_equal_single_runs(tmp_path, farm, singles):
    out = tmp_path / "sweep"
    code = cli(out, TRACTION, *sum((["--set", o] for o in SWEEP), []), "--cluster",
               farm.client.scheduler.address, "--batch-size", "5")  # 13 batches, the last of 4
    assert code == 0
    for i in range(64):
        assert series(out, i) == singles[i], f"variant {i}"
    rows = table(out)
    assert [int(r["variant"]) for r in rows] == list(range(64))
    assert all(r["status"] == "done" and r["failed"] == "0" and r["step"] == "50" for r in rows)
    for r in rows:  # sweep.csv holds each variant's last frame as its series.csv writes it
        last = singles[int(r["variant"])].splitlines()[-1]
        assert ",".join(r[c] for c in SERIES_COLUMNS) == last
    info = json.loads((out / "cantilever_traction_9" / "run.json").read_text())
    assert info["options"]["sweep"]["index"] == 9
    assert json.loads((out / "sweep.json").read_text())["variants"] == 64


def test_killed_worker_is_retried_on_another(tmp_path, farm, singles):
    """A worker killed (SIGKILL) in the middle of a batch: the batch runs again on another
    worker and every variant equals its single run. The kill comes from inside the first
    batch to start anywhere (patched into the workers), so it always lands on a busy worker."""
    plan = SweepPlan.create(TRACTION, SWEEP, tmp_path / "sweep", usd=False, batch_size=8)
    flag = str(tmp_path / "killed")

    def install_killer(flag):  # runs in each worker process
        import os
        import signal

        from warp_fvm.sim import cluster

        run = getattr(cluster, "_unpatched_run_batch", cluster.run_batch)
        cluster._unpatched_run_batch = run

        def run_batch(*args, **kwargs):
            try:  # the first batch of all workers: its worker dies here
                os.close(os.open(flag, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            except FileExistsError:
                return run(*args, **kwargs)
            os.kill(os.getpid(), signal.SIGKILL)

        cluster.run_batch = run_batch

    def remove_killer():
        from warp_fvm.sim import cluster

        cluster.run_batch = getattr(cluster, "_unpatched_run_batch", cluster.run_batch)

    before = set(farm.workers())
    farm.client.run(install_killer, flag)
    try:
        result = run_on_cluster(plan, farm)
    finally:  # the nanny restarts the killed worker (new address): wait for it
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and (set(farm.workers()) == before
                                               or len(farm.workers()) < 2):
            time.sleep(0.1)
        farm.client.run(remove_killer)
    assert os.path.exists(flag) and result.retries >= 1
    assert result.count("done") == 64 and not result.interrupted
    for i in range(64):
        assert series(plan.out_dir, i) == singles[i], f"variant {i}"


def test_task_that_raises_is_retried_then_reported_and_resumed(tmp_path, farm, capsys):
    out = tmp_path / "sweep"
    plan = SweepPlan.create(TRACTION, ["time.duration=0.02", f"material.young={YOUNG}"], out,
                            usd=False, batch_size=2)
    out.mkdir()
    (out / "cantilever_traction_5").write_text("in the way")  # variant 5 cannot get its folder
    workers = []
    result = run_on_cluster(plan, farm, retries=1,
                            on_result=lambda o: workers.append(o["worker"]) if "error" in o
                            else None)
    assert len(workers) == 2 and workers[0] != workers[1]  # the retry went to the other worker
    rows = table(out)
    assert [r["status"] for r in rows] == ["done"] * 4 + ["error"] * 2 + ["done"] * 2
    assert "FileExistsError" in rows[4]["reason"] and "(2 attempts)" in rows[4]["reason"]
    assert result.count("error") == 2 and result.retries == 1
    (out / "cantilever_traction_5").unlink()
    done_before = (out / "cantilever_traction_0" / "result.json").stat().st_mtime_ns
    capsys.readouterr()
    assert main(["sweep", "--resume", str(out), "--cluster", farm.client.scheduler.address]) == 0
    summary = capsys.readouterr().out
    assert "2 run in" in summary and "8 done, 0 failed, 0 error, 0 missing" in summary
    assert (out / "cantilever_traction_0" / "result.json").stat().st_mtime_ns == done_before
    assert [r["status"] for r in table(out)] == ["done"] * 8


def test_retry_bound_to_workers_that_have_left_runs_anyway(tmp_path, farm, monkeypatch, caplog):
    """A retry goes only to the other workers; if they have all left by then (the worker list it
    was given was stale), no worker could ever start it, so the client resubmits it to any. The
    stale list is simulated: the first one asked for after the failure names the failing worker
    and one that does not exist."""
    out = tmp_path / "sweep"
    plan = SweepPlan.create(TRACTION, ["time.duration=0.02", "material.young=[1e5,2e5]"], out,
                            usd=False, batch_size=2)
    out.mkdir()
    (blocker := out / "cantilever_traction_1").write_text("in the way")
    live, stale = farm.workers, []

    def on_result(o):
        if "error" in o:
            blocker.unlink()  # the retry can succeed wherever it runs
            stale.append([o["worker"], "tcp://192.0.2.1:9"])

    monkeypatch.setattr(farm, "workers", lambda: stale.pop() if stale else live())
    deadline = time.monotonic() + 60
    result = run_on_cluster(plan, farm, retries=1, on_result=on_result,
                            should_stop=lambda: time.monotonic() > deadline)
    assert not result.interrupted and result.retries == 1 and result.count("done") == 2
    assert "its workers left; resubmitted to any" in caplog.text
    assert [r["status"] for r in table(out)] == ["done", "done"]


def test_failing_variant_fails_alone(tmp_path, farm, cpu, capsys):
    out = tmp_path / "sweep"
    young = [1e6, 1e5, 2e6, 5e4]  # 1e5 and 5e4 invert a triangle
    code = cli(out, "crush", "--set", "material.young=[1e6,1e5,2e6,5e4]", "--set",
               "time.duration=0.5", "--cluster", farm.client.scheduler.address,
               "--batch-size", "4")
    assert code == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "variant 1 " in err[0] and "variant 3 " in err[1]
    assert all(line.startswith("error:") and "inverted" in line for line in err)
    rows = table(out)
    assert [r["status"] for r in rows] == ["done", "failed", "done", "failed"]
    assert rows[1]["step"] == "180" and "simulation failed at step 180" in rows[1]["reason"]
    for i, e in enumerate(young):
        scene = load_scene("crush", [f"material.young={e}", "time.duration=0.5"])
        alone = run_scene(scene, cpu, tmp_path / f"alone_{i}",
                          outputs=OutputOptions(usd=False, plot=False))
        assert (alone.failure is not None) == (i in (1, 3))
        assert series(out, i, "crush") == (tmp_path / f"alone_{i}" / "series.csv").read_text()


def test_interrupted_client_keeps_what_ended_and_resume_runs_the_rest(tmp_path, farm, singles,
                                                                      capsys):
    plan = SweepPlan.create(TRACTION, SWEEP, tmp_path / "sweep", usd=False, batch_size=8)
    seen = []
    result = run_on_cluster(plan, farm, window=2, on_result=seen.append,
                            should_stop=lambda: len(seen) >= 2)
    assert result.interrupted
    ended = sorted(result.rows)
    assert 16 <= len(ended) < 64 and all(r["status"] == "done" for r in result.rows.values())
    rows = table(plan.out_dir)
    assert len(rows) == 64 and sum(r["status"] == "done" for r in rows) == len(ended)
    assert {r["status"] for r in rows} == {"done", "missing"}
    farm.client.wait_for_workers(2)
    capsys.readouterr()
    code = main(["sweep", "--resume", str(plan.out_dir), "--cluster",
                 farm.client.scheduler.address, "--batch-size", "16"])
    assert code == 0
    ran = int(capsys.readouterr().out.split(" run in ")[0].rsplit(" ", 1)[1])
    assert ran == 64 - len(ended)  # the resumed sweep ran only what was missing
    for i in range(64):
        assert series(plan.out_dir, i) == singles[i], f"variant {i}"
    assert all(r["status"] == "done" for r in table(plan.out_dir))


def test_sigint_to_the_cli_keeps_what_ended_and_resume_finishes(tmp_path, farm, singles):
    # the real command with its own local cluster (--workers 2), stopped by SIGINT mid-sweep;
    # the workers ignore it, the client stops the sweep
    out = tmp_path / "sweep"
    proc = subprocess.Popen([sys.executable, "-m", "warp_fvm", "sweep", TRACTION,
                             *sum((["--set", o] for o in SWEEP), []), "--workers", "2",
                             "--batch-size", "1", "--no-usd", "--quiet", "--out", str(out)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None and not (
            (out / "sweep.csv").exists() and len(table(out)) >= 2):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C does: the client and its workers
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted:" in err and "--resume" in err and "Traceback" not in err
    ended = [int(r["variant"]) for r in table(out) if r["status"] == "done"]
    assert 2 <= len(ended) < 64
    assert all((out / f"cantilever_traction_{i}" / "result.json").exists() for i in ended)
    assert main(["sweep", "--resume", str(out), "--quiet", "--batch-size", "16", "--cluster",
                 farm.client.scheduler.address]) == 0
    for i in range(64):
        assert series(out, i) == singles[i], f"variant {i}"


def test_local_batches_without_dask(tmp_path, singles):
    # --batch-size alone: the batches run in this process; the plain sweep imports no Dask
    out = tmp_path / "local"
    code = f"""if True:
        import sys
        from warp_fvm.cli import main
        args = {["sweep", TRACTION, *sum((["--set", o] for o in SWEEP), []), "--quiet",
                 "--no-usd"]}
        assert main(args + ["--out", {str(tmp_path / "plain")!r}]) == 0
        assert main(args + ["--out", {str(out)!r}, "--batch-size", "24"]) == 0
        print("dask" in sys.modules, "distributed" in sys.modules)"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["False", "False"]
    for i in range(64):
        assert series(out, i) == singles[i], f"variant {i}"
    assert [r["status"] for r in table(out)] == ["done"] * 64


def test_setup_warning_once_and_unstable_variants_fail_alone(tmp_path, capsys):
    code = cli(tmp_path / "o", TRACTION, "--set", "time.dt=6e-3", "--set", "time.duration=0.3",
               "--set", "material.young=[1e5,2e5,3e5]", "--batch-size", "3")
    assert code == 3
    err = capsys.readouterr().err.splitlines()
    warnings = [line for line in err if line.startswith("warning:")]
    assert len(warnings) == 1 and "exceeds the predicted critical step" in warnings[0]
    assert len([line for line in err if line.startswith("error:")]) == 3
    assert [r["status"] for r in table(tmp_path / "o")] == ["failed"] * 3


def test_same_sweep_again_runs_nothing_another_is_refused(tmp_path, capsys):
    args = [TRACTION, "--set", "time.duration=0.02", "--set", "material.young=[1e5,2e5]",
            "--batch-size", "1"]
    assert cli(tmp_path / "o", *args) == 0
    assert main(["sweep", *args, "--out", str(tmp_path / "o"), "--no-usd"]) == 0
    assert " 0 run in " in capsys.readouterr().out
    assert cli(tmp_path / "o", *args, "--set", "material.poisson=0.4") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds another sweep" in err[0]


def test_auto_batch_size(tmp_path):
    plan = SweepPlan.create(TRACTION, SWEEP, tmp_path)  # 64 small, short variants
    assert auto_batch_size(plan, slots=2) == 32  # an equal share of the slots at most
    assert auto_batch_size(plan, slots=64) == 1
    assert auto_batch_size(plan, slots=2, cuda=True) == 32
    big = SweepPlan.create(TRACTION, ["time.duration=20", "mesh.cells=[200,50]",
                                      "material.young=[1e5,2e5]"], tmp_path)
    assert auto_batch_size(big, slots=1) == 1  # 20000 triangles x 20000 steps fill a task
    assert auto_batch_size(big, slots=1, cuda=True) == 2  # but not a GPU


@pytest.mark.parametrize("args, flag", [
    (["cantilever_traction", "--workers", "0"], "--workers"),
    (["cantilever_traction", "--workers", "2", "--cluster", "tcp://x:1"], "--workers"),
    (["cantilever_traction", "--resume", "somewhere"], "--resume"),
    (["cantilever_traction", "--workers", "2", "--gpus-per-worker", "2"], "--gpus-per-worker"),
    (["cantilever_traction", "--batch-size", "2", "--one-by-one"], "--one-by-one"),
    (["--workers", "2"], "SCENE"),
    (["cantilever_traction", "--workers", "2", "--device", "cuda:1"], "--device"),
])
def test_farm_flag_errors_exit_2(tmp_path, capsys, args, flag):
    assert main(["sweep", *args, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and flag in err[0]
    assert not (tmp_path / "o").exists()


def test_resume_needs_a_farmed_sweep_folder(tmp_path, capsys):
    assert main(["sweep", "--resume", str(tmp_path)]) == 2
    assert "no sweep.json" in capsys.readouterr().err


def test_progress_line():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    stream = Tty()
    show = FarmProgress(stream, interval=0.0)
    show(Progress(total=64, done=40, failed=1, error=0, running=16, ran=41, elapsed=2.0))
    show.close()
    line = stream.getvalue()
    assert line.startswith("\r41/64 variants: 40 done, 1 failed, 0 error, 16 running, 20.5 "
                           "variants/s") and line.endswith("\n")
