"""Checkpoints: the full dynamic state of a run, so that ``warp-fvm resume DIR`` continues it.

``DIR/run.json`` records how the run was started (the scene as parsed from TOML, after
``--set`` overrides, and the output options); ``DIR/checkpoint.npz`` holds the state at an output
frame: positions, velocities and start positions in the run's precision, the step count, the
device clock and the external work. Both are written beside and renamed into place, so a
checkpoint is always whole. Restoring one reproduces the uninterrupted run bitwise on the CPU.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..errors import SceneError

RUN_FILE, CHECKPOINT_FILE = "run.json", "checkpoint.npz"


def _atomic_write(path: Path, write) -> None:
    tmp = path.with_name(f".{path.name}.partial")
    with open(tmp, "wb") as f:
        write(f)
    os.replace(tmp, path)


def write_run_info(out_dir: Path, scene, options: dict) -> None:
    info = {"scene": scene.raw, "source": scene.source, "options": options}
    _atomic_write(out_dir / RUN_FILE, lambda f: f.write(json.dumps(info, indent=1).encode()))


def read_run_info(out_dir: Path) -> dict:
    path = Path(out_dir) / RUN_FILE
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise SceneError("not a run folder of warp-fvm (no run.json)", str(out_dir)) from None
    except (OSError, ValueError) as exc:
        raise SceneError(f"cannot read run.json: {exc}", str(path)) from None


def save_checkpoint(out_dir: Path, sim) -> None:
    """Save ``sim.checkpoint_arrays()`` (the state, x0, step, detector memory) atomically."""
    arrays = sim.checkpoint_arrays()
    _atomic_write(Path(out_dir) / CHECKPOINT_FILE, lambda f: np.savez(f, **arrays))


def load_checkpoint(out_dir: Path, sim) -> None:
    """Restore the state saved by ``save_checkpoint`` into ``sim`` (same scene and precision)."""
    path = Path(out_dir) / CHECKPOINT_FILE
    try:
        with np.load(path) as data:
            saved = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise SceneError("no checkpoint saved yet", str(path)) from None
    except (OSError, KeyError, ValueError) as exc:
        raise SceneError(f"cannot read checkpoint: {exc}", str(path)) from None
    expected = sim.checkpoint_arrays()
    for key, value in expected.items():
        got = saved.get(key)
        if got is None or got.shape != value.shape or got.dtype != value.dtype:
            if key == "state_a" and got is not None and got.dtype == value.dtype:
                continue  # the acceleration buffer is sized by the solver
            raise SceneError(f"checkpoint does not match the run's mesh, precision or solver "
                             f"({key})", str(path))
    sim.restore(saved)
