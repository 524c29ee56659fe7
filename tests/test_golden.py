"""Golden outputs: every shipped scene (and each integrator, assembly, precision and a sweep) gives
bit for bit the ``series.csv`` and USD points recorded in ``tests/golden/`` (made by
``tests/golden/make_golden.py``; see its docstring for when they are regenerated)."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "golden"))
from make_golden import CASES, HERE, run_case  # noqa: E402


@pytest.mark.parametrize("name", sorted(CASES))
def test_outputs_equal_the_golden_files(cpu, tmp_path, name):
    golden = dict(np.load(HERE / f"{name}.npz"))
    got = run_case(CASES[name], tmp_path / "out")
    assert int(got["rc"]) == int(golden["rc"])
    assert sorted(got) == sorted(golden)
    for key, value in golden.items():
        if key.startswith("series/"):
            assert str(got[key]) == str(value), f"{name}: {key} differs"
        elif key.startswith("points/"):
            assert got[key].shape == value.shape, f"{name}: {key} frame count differs"
            np.testing.assert_array_equal(got[key], value, err_msg=f"{name}: {key}")
