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

from .errors import SceneError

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
    loads = sim.model.loads
    arrays = dict(x=sim.state.x.numpy(), v=sim.state.v.numpy(), x0=sim.x0.numpy(),
                  step=np.int64(sim.step_count), clock=loads.clock.numpy(), work=loads.work.numpy())
    _atomic_write(Path(out_dir) / CHECKPOINT_FILE, lambda f: np.savez(f, **arrays))


def load_checkpoint(out_dir: Path, sim) -> None:
    """Restore the state saved by ``save_checkpoint`` into ``sim`` (same scene and precision)."""
    path = Path(out_dir) / CHECKPOINT_FILE
    try:
        data = np.load(path)
        x, v, x0 = data["x"], data["v"], data["x0"]
    except FileNotFoundError:
        raise SceneError("no checkpoint saved yet", str(path)) from None
    except (OSError, KeyError, ValueError) as exc:
        raise SceneError(f"cannot read checkpoint: {exc}", str(path)) from None
    if x.shape != sim.state.x.shape + (2,) or x.dtype != sim.model.np_scalar:
        raise SceneError("checkpoint does not match the run's mesh or precision", str(path))
    sim.state.x.assign(x)
    sim.state.v.assign(v)
    sim.x0.assign(x0)
    sim.model.loads.clock.assign(data["clock"])
    sim.model.loads.work.assign(data["work"])
    sim.step_count = int(data["step"])
    sim.restart()
