"""warp-fvm sweep: batched variants equal runs of each variant alone (CPU)."""

import csv
import json

import numpy as np
import pytest

from conftest import SCENES
from warp_fvm import load_scene
from warp_fvm.sim.sweep import expand_sweep, run_sweep, stacked_simulation
from warp_fvm.cli import main
from warp_fvm.sim.runner import OutputOptions, run_scene


def read_series(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=np.float64)


def _sweep(tmp_path, name, overrides, args=()):
    out = tmp_path / "sweep"
    code = main(["sweep", str(SCENES / f"{name}.toml"), "--out", str(out), "--quiet",
                 *sum((["--set", o] for o in overrides), []), *args])
    return code, out


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_sweep_of_young_equals_single_runs(tmp_path, cpu, precision):
    # traction scene: exercises per-variant external work; three moduli
    common = ["time.duration=0.1", f"precision={precision}"]
    code, out = _sweep(tmp_path, "cantilever_traction",
                       common + ["material.young=[1e5,1.5e5,2e5]"], ["--no-usd"])
    assert code == 0
    for i, young in enumerate([1e5, 1.5e5, 2e5]):
        scene = load_scene(SCENES / "cantilever_traction.toml",
                           common + [f"material.young={young}"])
        single = run_scene(scene, cpu, tmp_path / f"single_{i}",
                           outputs=OutputOptions(usd=False, plot=False))
        head, batched = read_series(out / f"cantilever_traction_{i}" / "series.csv")
        _, alone = read_series(single.out_dir / "series.csv")
        assert batched.shape == alone.shape and batched.shape[0] == 11
        np.testing.assert_allclose(batched, alone, rtol=1e-12, atol=1e-12)
        if precision == "float64":
            assert np.array_equal(batched, alone)  # same summation order: bit for bit
        info = json.loads((out / f"cantilever_traction_{i}" / "run.json").read_text())
        assert info["options"]["sweep"] == {"index": i,
                                            "overrides": common + [f"material.young={young}"]}
    # the three moduli really differ
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert [int(r["variant"]) for r in rows] == [0, 1, 2]
    assert len({r["probe_uy"] for r in rows}) == 3
    assert all(r["step"] == "100" and r["failed"] == "0" for r in rows)


def test_sweep_meshes_and_product_with_gravity(tmp_path, cpu):
    # different meshes (cells) x two densities: 4 variants, folders and USD stages
    common = ["time.duration=0.03"]
    code, out = _sweep(tmp_path, "cantilever_gravity",
                       common + ["mesh.cells=[[14,4],[7,2]]", "material.density=[100,50]"])
    assert code == 0
    combos = [((14, 4), 100), ((14, 4), 50), ((7, 2), 100), ((7, 2), 50)]
    for i, (cells, rho) in enumerate(combos):
        folder = out / f"cantilever_gravity_{i}"
        assert (folder / "series.csv").exists() and (folder / "run.json").exists()
        assert (folder / f"cantilever_gravity_{i}.usd").exists()
        scene = load_scene(SCENES / "cantilever_gravity.toml",
                           common + [f"mesh.cells=[{cells[0]},{cells[1]}]",
                                     f"material.density={rho}"])
        single = run_scene(scene, cpu, tmp_path / f"single_{i}",
                           outputs=OutputOptions(usd=False, plot=False))
        _, batched = read_series(folder / "series.csv")
        _, alone = read_series(single.out_dir / "series.csv")
        np.testing.assert_allclose(batched, alone, rtol=1e-12, atol=1e-12)
    assert len(list(csv.DictReader(open(out / "sweep.csv")))) == 4


def test_sweep_positions_match_and_one_by_one(tmp_path, cpu):
    scenes = [load_scene(SCENES / "cantilever_traction.toml",
                         ["time.duration=0.02", f"material.poisson={nu}"]) for nu in (0.2, 0.4)]
    batch = stacked_simulation(scenes, cpu)
    batch.step(20)
    r = run_sweep([(s, []) for s in scenes], cpu, tmp_path / "obo", usd=False, one_by_one=True)
    assert r.failure is None and r.steps == 20
    x = batch.positions()
    for i, s in enumerate(scenes):
        from warp_fvm import Simulation

        alone = Simulation(s, cpu)
        alone.step(20)
        v = batch.model.vertex_offsets
        assert np.array_equal(x[v[i]:v[i + 1]], alone.positions())
        assert (tmp_path / "obo" / f"cantilever_traction_{i}" / "series.csv").exists()


@pytest.mark.parametrize("override, key", [
    ("time.dt=[1e-3,5e-4]", "time.dt"),
    ("precision=[\"float32\",\"float64\"]", "precision"),
    ("damping.mass=[1.0,2.0]", "damping"),
    ("integrator.energy_growth=[0.5,0.7]", "integrator.energy_growth"),
])
def test_sweep_shared_keys_must_agree(tmp_path, capsys, override, key):
    code, out = _sweep(tmp_path, "cantilever_gravity", [override])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and key in err[0]
    assert not out.exists()


def test_sweep_other_integrator_refused(tmp_path, capsys):
    code, _ = _sweep(tmp_path, "cantilever_gravity",
                     ["integrator.method=verlet", "material.young=[1e5,2e5]"])
    assert code == 2 and "integrator.method" in capsys.readouterr().err


def test_list_override_of_a_list_key_is_plain():
    variants = expand_sweep(SCENES / "cantilever_gravity.toml",
                            ["gravity.acceleration=[0.0,-5.0]", "material.young=[1e5,2e5]"])
    assert len(variants) == 2
    assert all(s.gravity == (0.0, -5.0) for s, _ in variants)
    assert [s.material.young for s, _ in variants] == [1e5, 2e5]


def test_failing_variant_exits_3(tmp_path, capsys):
    code, out = _sweep(tmp_path, "crush", ["material.young=[1e6,1e5]"], ["--no-usd"])
    assert code == 3
    err = capsys.readouterr().err
    assert "variant 1" in err and "inverted" in err
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert [r["failed"] for r in rows] == ["0", "1"]
    _, a = read_series(out / "crush_0" / "series.csv")
    _, b = read_series(out / "crush_1" / "series.csv")
    assert len(a) == len(b) > 1
