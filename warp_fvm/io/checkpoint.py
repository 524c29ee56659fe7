"""Checkpoints: the full dynamic state of a run, so that ``warp-fvm resume DIR`` continues it.

``DIR/run.json`` records how the run was started: the scene as parsed from TOML (after ``--set``
overrides), the output options and a random ``run_id``. ``DIR/checkpoint.npz`` holds the state
at an output frame (``Simulation.checkpoint_arrays()``: positions, velocities and start
positions in the run's precision, the step count, the device clock, the external work, the
failure detector's memory) and ``run_hash``, the SHA-256 of the run.json it belongs to
(``run_hash``: scene, options and run_id), so that a checkpoint of another run (an older run in
the same folder, a copied file) is refused. Both files are written beside and renamed into
place, so each is always whole.

Both are read as untrusted input: a regular file within a size limit, JSON or ``.npz`` of the
expected structure, every array of the expected shape and dtype, every value finite and
consistent with the run (the step an output frame of it, the clock equal to the step, the start
positions those of the scene, fixed vertices at rest). Anything else is ``SceneError`` (exit 2):
``PATH: cannot read checkpoint: what is wrong``. Restoring a checkpoint reproduces the
uninterrupted run bitwise on the CPU.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import uuid
import zipfile
from pathlib import Path

import numpy as np

from ..errors import SceneError
from .safefile import MAX_RUN_INFO_BYTES, atomic_write, read_regular

RUN_FILE, CHECKPOINT_FILE = "run.json", "checkpoint.npz"

# run.json "options": name -> (check, what it must be)
_CHOICES = {"assembly": ("atomic", "gather"), "stepping": ("auto", "resident", "launches"),
            "vtk_compress": ("none", "zlib")}
_BOOLS = ("usd", "deterministic", "vtk", "plot")
_COUNTS = ("checkpoint_every", "max_steps", "usd_chunk_frames")
MAX_THICKNESS = 1e30  # [m]: the USD's float32 points hold ±T/2 with room for the extent


def run_hash(info: dict) -> str:
    """SHA-256 (hex) of a run.json's scene, options and run_id, canonically serialised."""
    text = json.dumps({k: info.get(k) for k in ("scene", "options", "run_id")},
                      sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def write_run_info(out_dir: Path, scene, options: dict) -> dict:
    """Write ``out_dir/run.json`` (a new run_id); returns what it holds."""
    info = {"scene": scene.raw, "source": scene.source, "options": options,
            "run_id": uuid.uuid4().hex}
    atomic_write(Path(out_dir) / RUN_FILE,
                 lambda f: f.write(json.dumps(info, indent=1).encode()), durable=True)
    return info


def _check_options(options, fail) -> None:
    from ..core.fields import FIELDS

    if not isinstance(options, dict):
        fail("options must be a JSON object")
    for name in _BOOLS:
        if name in options and not isinstance(options[name], bool):
            fail(f"options.{name} must be true or false")
    for name in _COUNTS:
        v = options.get(name)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
            fail(f"options.{name} must be null or an integer >= 1")
    for name, choices in _CHOICES.items():
        if name in options and options[name] not in choices:
            fail(f"options.{name} must be one of {', '.join(choices)}")
    t = options.get("usd_thickness", 0.0)
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0 <= t <= MAX_THICKNESS:
        fail(f"options.usd_thickness must be a number in [0, {MAX_THICKNESS:g}]")
    c = options.get("usd_color")
    if c is not None and c not in FIELDS:
        fail(f"options.usd_color must be null or one of {', '.join(FIELDS)}")
    if "sweep" in options and not isinstance(options["sweep"], dict):
        fail("options.sweep must be a JSON object")


def read_run_info(out_dir: Path) -> dict:
    """``out_dir/run.json``, checked: a JSON object with the scene (an object), its source (a
    string), the options (of the right types) and the run_id (a string), when present."""
    path = Path(out_dir) / RUN_FILE
    if not path.exists() and not path.is_symlink():
        raise SceneError("not a run folder of warp-fvm (no run.json)", str(out_dir))

    def fail(message):
        raise SceneError(f"cannot read run.json: {message}", str(path))

    data = read_regular(path, MAX_RUN_INFO_BYTES, what="run.json")
    try:
        info = json.loads(data.decode("utf-8"))
    except RecursionError:
        fail("nested too deeply")
    except (UnicodeDecodeError, ValueError) as exc:
        fail(f"not JSON ({exc})")
    if not isinstance(info, dict):
        fail("not a JSON object")
    if not isinstance(info.get("scene"), dict):
        fail("the key 'scene' (an object: the scene as run) is missing")
    if "source" in info and not isinstance(info["source"], str):
        fail("source must be a string")
    if "run_id" in info and not isinstance(info["run_id"], str):
        fail("run_id must be a string")
    _check_options(info.get("options", {}), fail)
    return info


def scene_of_run(info: dict, out_dir: Path):
    """The ``Scene`` of a run.json read by ``read_run_info`` (its mesh path relative to the
    original scene file, ``source``); ``SceneError`` naming run.json when it is not valid."""
    from .scene import parse_scene

    run_file = str(Path(out_dir) / RUN_FILE)
    try:
        return parse_scene(info["scene"], info.get("source", run_file))
    except SceneError as err:
        raise SceneError(f"cannot read run.json: its scene is not valid ({err})",
                         run_file) from None


def _run_hash_of(out_dir: Path) -> str:
    return run_hash(read_run_info(out_dir))


def save_checkpoint(out_dir: Path, sim, hash_: str | None = None, *,
                    durable: bool = True) -> None:
    """Save ``sim.checkpoint_arrays()`` (the state, x0, step, detector memory) and the hash of
    the run.json it belongs to (default: ``out_dir``'s), atomically (``fsync`` first when
    ``durable``)."""
    arrays = dict(sim.checkpoint_arrays())
    arrays["run_hash"] = np.array(hash_ or _run_hash_of(out_dir))
    atomic_write(Path(out_dir) / CHECKPOINT_FILE, lambda f: np.savez(f, **arrays),
                 durable=durable)


def load_checkpoint(out_dir: Path, sim, hash_: str | None = None, *,
                    total_steps: int | None = None) -> None:
    """Restore the state saved by ``save_checkpoint`` into ``sim`` (same scene and precision),
    after checking it (module docstring): ``hash_`` is the run.json's ``run_hash`` (default:
    ``out_dir``'s), ``total_steps`` the run's last step (default: the scene's)."""
    path = Path(out_dir) / CHECKPOINT_FILE

    def fail(message):
        raise SceneError(f"cannot read checkpoint: {message}", str(path))

    if not path.exists() and not path.is_symlink():
        raise SceneError("no checkpoint saved yet", str(path))
    expected = sim.checkpoint_arrays()
    sizes = {f"{k}.npy": np.asarray(v).nbytes for k, v in expected.items()}
    n = sim.model.vertex_count
    sizes["state_a.npy"] = max(sizes.get("state_a.npy", 0), n * 2 * 8)
    sizes["run_hash.npy"] = 1024
    limit = sum(sizes.values()) + 2**20
    data = read_regular(path, 2 * limit, what="checkpoint")
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            for member in z.infolist():
                if member.filename not in sizes:
                    fail(f"unexpected entry {member.filename!r}")
                if member.file_size > sizes[member.filename] + 4096:
                    fail(f"entry {member.filename!r} is larger than this run's state")
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            saved = {k: npz[k] for k in npz.files}
    except SceneError:
        raise
    except (OSError, KeyError, ValueError, TypeError, EOFError, zipfile.BadZipFile,
            MemoryError) as exc:
        fail(f"not a checkpoint of warp-fvm ({type(exc).__name__}: {exc})")

    got_hash = saved.pop("run_hash", None)
    if got_hash is None or got_hash.shape != () or got_hash.dtype.kind != "U":
        fail("it records no run hash (written by an older warp-fvm?): cannot tell it belongs to "
             "this run")
    if str(got_hash) != (hash_ or _run_hash_of(out_dir)):
        fail("it belongs to another run (its scene, options or run id differ from run.json)")
    for key in saved:
        if key not in expected:
            fail(f"unexpected array {key!r}")
    for key, value in expected.items():
        got = saved.get(key)
        if got is None:
            fail(f"the array {key!r} is missing")
        value = np.asarray(value)
        if got.dtype != value.dtype:
            fail(f"{key} has dtype {got.dtype}, not {value.dtype} (another precision or solver)")
        if key == "state_a":  # the acceleration buffer is sized by the solver: [1] or [n]
            if got.ndim != value.ndim or got.shape[1:] != value.shape[1:] or \
                    got.shape[0] not in (1, n):
                fail(f"state_a has shape {got.shape}")
        elif got.shape != value.shape:
            fail(f"{key} has shape {got.shape}, not {value.shape} (another mesh?)")
        if got.dtype.kind == "f" and key != "detectors" and not np.isfinite(got).all():
            fail(f"{key} holds values that are not finite")
    step = int(saved["step"])
    total = sim.total_steps if total_steps is None else total_steps
    every = sim.output_every
    if not 0 <= step <= total or (step % every and step != total):
        fail(f"step = {step} is not an output frame of this run (every {every} steps from 0 "
             f"to {total})")
    if saved["state_clock"].ravel()[0] != step:
        fail(f"the clock ({int(saved['state_clock'].ravel()[0])}) differs from step = {step}")
    if np.isinf(saved["detectors"]).any():
        fail("the failure detector's memory holds infinities")
    if not np.array_equal(saved["x0"], np.asarray(expected["x0"])):
        fail("x0 differs from the start positions of this run's scene")
    fixed = sim.model.fixed_mask[: len(saved["x0"])]
    if fixed.any() and (not np.array_equal(saved["state_x"][fixed], saved["x0"][fixed])
                        or np.any(saved["state_v"][fixed] != 0)):
        fail("fixed vertices have moved")
    work = saved["state_work"]
    if work.size and not all(math.isfinite(float(w)) for w in work.ravel()):
        fail("the external work is not finite")
    sim.restore(saved)
