"""The one benchmark harness: timing, the results header (device and model, CUDA driver, CPU and
cores, Warp, NumPy, Python, git commit, UTC date: ``# key: value`` lines atop a CSV or text table,
a JSON file's ``header``), writers, tables, figures, repeated options, the loop over meshes and
the checked stepping loop (``run_checked``).
Scripts run as ``python benchmarks/NAME.py``; ``validation/`` ones put this folder on sys.path.
"""

import argparse
import contextlib
import csv
import functools
import itertools
import json
import os
import platform
import statistics
import subprocess
import time
from datetime import datetime, timezone
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
DOCS = HERE.parent / "docs"
GPU_MODELS = ("h100", "h200", "a100", "l40", "b200")


def synced(step, device):
    """A batch: ``step()``, then wait until ``device`` has finished."""
    import warp as wp
    return lambda: (step(), wp.synchronize_device(device))


def time_batches(batches: dict, repeats: int = 5, *, warmup: int = 1, min_seconds: float = 0.0,
                 best: bool = False) -> dict:
    """{name: median (``best``: minimum) wall time of one call [s]} of each batch (a callable
    doing fixed work, e.g. ``synced`` ``sim.step(n)``): ``warmup`` untimed calls each, then the
    batches take turns (machine noise hits them alike), ``repeats`` rounds (≥ 1) and until
    ``min_seconds`` [s] have passed."""
    for batch in batches.values():
        for _ in range(warmup):
            batch()
    times = {name: [] for name in batches}
    start = time.perf_counter()
    for rounds in itertools.count(1):
        for name, batch in batches.items():
            t0 = time.perf_counter()
            batch()
            times[name].append(time.perf_counter() - t0)
        if rounds >= repeats and time.perf_counter() - start >= min_seconds:
            break
    reduce = min if best else statistics.median
    return {name: reduce(t) for name, t in times.items()}


def time_batch(batch, repeats: int = 5, **options) -> float:
    """Wall time of one call of ``batch`` [s] (``time_batches`` of that batch alone)."""
    return time_batches({"batch": batch}, repeats, **options)["batch"]


def rate_fields(seconds_per_step: float, triangles: int) -> dict:
    """The CSV fields of a step time [s]: seconds per step, steps and triangle-steps per second."""
    return dict(seconds_per_step=seconds_per_step, steps_per_second=1 / seconds_per_step,
                triangle_steps_per_second=triangles / seconds_per_step)


def rate_cells(seconds_per_step: float, triangles: int) -> tuple:
    """Table values of a step time [s]: µs per step, steps/s, triangle-steps/s."""
    return 1e6 * seconds_per_step, 1 / seconds_per_step, triangles / seconds_per_step


def init_device(name: str = "cpu"):
    """Quiet Warp, initialise it and return the device ``name`` (``cpu``, ``cuda:0``, ...)."""
    import warp as wp
    from warp_fvm import quiet
    quiet()
    wp.init()
    return wp.get_device(name)


def _device(device):
    import warp as wp
    return device if hasattr(device, "is_cpu") else wp.get_device(str(device))


def device_tag(device) -> str:
    """File-name suffix: "" on the CPU, else "_" + its GPU_MODELS entry or first 16 alnums."""
    if (device := _device(device)).is_cpu:
        return ""
    name = device.name.lower()
    return "_" + next((m for m in GPU_MODELS if m in name), "".join(filter(str.isalnum, name))[:16])


def describe(device) -> str:
    """``cpu (<name>)``: the device and its model name, for table titles."""
    return f"{device} ({_device(device).name})"


def device_fields(device) -> dict:
    """CSV fields naming the device: device (``cpu``, ``cuda:0``) and name (its model)."""
    return dict(device=str(device), name=_device(device).name)


def benchmark_scene(nx: int, ny: int, precision: str = "float32", dt: float = 1e-5, *overrides):
    """``cantilever_gravity`` on nx × ny cells, step dt [s], 1000 s long, more KEY=VALUEs."""
    from warp_fvm import load_scene
    return load_scene("cantilever_gravity", [f"mesh.cells=[{nx},{ny}]", f'precision="{precision}"',
                                             f"time.dt={dt}", "time.duration=1000", *overrides])


def _command(*args) -> str:
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        return subprocess.run(args, capture_output=True, text=True, timeout=10,
                              cwd=HERE).stdout.strip()
    return ""


@functools.cache
def _nvidia_driver() -> str:
    """The driver version nvidia-smi reports ("" without it), asked once per process."""
    smi = _command("nvidia-smi", "--query-gpu=driver_version", "--format=csv,noheader")
    return smi.splitlines()[0] if smi else ""


@functools.cache
def _machine() -> dict:
    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError, StopIteration):
        cpu = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo")
                   if line.startswith("model name"))
    commit = os.environ.get("WARP_FVM_COMMIT", "")  # names a copy of the tree without its .git
    if not commit and (commit := _command("git", "rev-parse", "--short=12", "HEAD")):
        if _command("git", "status", "--porcelain", "--untracked-files=no"):
            commit += "+dirty"
    return dict(cpu=cpu, cores=os.cpu_count(), commit=commit)


def header(device="cpu") -> dict:
    """The results header of ``device`` (module docstring) as {key: text}."""
    import numpy as np
    import warp as wp
    device = _device(device)
    h = dict(device=str(device), device_name=device.name)
    if device.is_cuda:
        driver = wp.get_cuda_driver_version()  # (major, minor) in Warp >= 1.10, an int before
        if isinstance(driver, int):
            driver = (driver // 1000, driver % 1000 // 10) if driver else None
        h["cuda_driver"] = ".".join(map(str, driver)) if driver else "unknown"
        if smi := _nvidia_driver():
            h["nvidia_driver"] = smi
    return dict(h, **_machine(), warp=wp.__version__, numpy=np.__version__,
                python=platform.python_version(),
                date=datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%MZ"))


def header_text(device="cpu") -> str:
    """The header as ``# key: value`` lines."""
    return "".join(f"# {k}: {v}\n" for k, v in header(device).items())


def result_path(name: str, device="cpu", ext: str = "csv", folder: Path | None = None) -> Path:
    """``folder``/NAME<device tag or _cpu>.EXT, folder default benchmarks/results/."""
    return Path(folder or RESULTS) / f"{name}{device_tag(device) or '_cpu'}.{ext}"


def csv_path(args, device) -> Path:
    """The ``--csv`` of a ``parser(csv_file=NAME)``: as given, else result_path(NAME, device)."""
    return args.csv or result_path(args.csv_name, device)


def _open(path) -> Path:
    (path := Path(path)).parent.mkdir(parents=True, exist_ok=True)
    return path


def write_csv(path, rows: list[dict], columns=None, *, device="cpu", fmt=None) -> Path:
    """Write the header and ``rows`` (in ``columns``, default the first row's keys; other keys
    left out; ``fmt``, e.g. ``".4g"``, formats floats) to the CSV ``path``. Returns the path."""
    with open(path := _open(path), "w", newline="") as f:
        f.write(header_text(device))
        w = csv.DictWriter(f, fieldnames=list(columns or rows[0]),
                           extrasaction="raise" if columns is None else "ignore")
        w.writeheader()
        w.writerows(rows if fmt is None else [{k: format(v, fmt) if isinstance(v, float) else v
                                               for k, v in r.items()} for r in rows])
    return path


def read_csv(path) -> list[dict]:
    """The rows of a CSV file written by ``write_csv`` (header lines skipped), as text."""
    with open(path) as f:
        return list(csv.DictReader(line for line in f if not line.startswith("#")))


def write_json(path, data, *, device="cpu") -> Path:
    """Write {"header": ..., "data": data} to ``path``. Returns the path."""
    (path := _open(path)).write_text(json.dumps(dict(header=header(device), data=data), indent=1))
    return path


def read_json(path):
    """The data of a JSON file written by ``write_json``."""
    return json.loads(Path(path).read_text())["data"]


def write_text(path, text: str, *, device="cpu") -> Path:
    """Write the header, then ``text`` (a printed table), to ``path``. Returns the path."""
    (path := _open(path)).write_text(header_text(device) + text)
    return path


class Table:
    """A console table of columns (header, width [< 0: left-aligned], format spec)."""

    def __init__(self, *columns):
        self.columns = [(name, f"<{-w}" if w < 0 else f">{w}", spec) for name, w, spec in columns]

    def header(self) -> str:
        return " ".join(format(name, align) for name, align, _ in self.columns)

    def row(self, *values) -> str:
        return " ".join(format(v, align + spec)
                        for v, (_, align, spec) in zip(values, self.columns))

    def keys(self) -> list[str]:
        return [name for name, _, _ in self.columns]

    def line(self, row: dict) -> str:
        """The row of ``row``'s values under the column headers (its keys)."""
        return self.row(*(row[name] for name in self.keys()))


def rate_table() -> Table:
    """The step-rate table: cells, triangles and the ``rate_cells`` values."""
    return Table(("cells", 10, ""), ("triangles", 10, ""), ("us/step", 10, ".2f"),
                 ("steps/s", 12, ",.0f"), ("tri-steps/s", 12, ".3g"))


def figure(*args, **kwargs):
    """(fig, axes) of ``matplotlib.pyplot.subplots(*args, **kwargs)`` on the Agg backend."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt.subplots(*args, **kwargs)


def save(fig, path, dpi: int = 120, **layout) -> Path:
    """Lay out (``tight_layout(**layout)``), save as ``path`` and close ``fig``."""
    import matplotlib.pyplot as plt
    fig.tight_layout(**layout)
    fig.savefig(_open(path), dpi=dpi)
    plt.close(fig)
    return Path(path)


def run_checked(sim, every: int, sample=None):
    """Step ``sim`` to its end ``every`` steps at a time: the ``sample(frame)`` of each output
    frame, taken before its failure check, and the SimulationFailure that stopped it (or None)."""
    from warp_fvm import SimulationFailure

    samples = []
    try:
        while sim.step_count < sim.total_steps:
            sim.step(every)
            frame = sim.diagnostics()
            samples.append(sample and sample(frame))
            sim.check(frame)
    except SimulationFailure as exc:
        return samples, exc
    return samples, None


def parse_sizes(text: str) -> list[tuple[str, int, int]]:
    """``"14x4,50x12"`` → [("14x4", 14, 4), ("50x12", 50, 12)]: (label, nx, ny) of each mesh."""
    return [(label, *(int(s) for s in label.split("x"))) for label in text.split(",")]


def parser(doc: str, *, device: bool = True, quick: str | None = None,
           out: Path | None = None, csv_file: str | None = None, sizes: str | None = None,
           steps: int | None = 200, repeats: int = 5) -> argparse.ArgumentParser:
    """A parser, help ``doc``, with ``--device``, ``--quick`` (its help), ``--out`` (its default),
    ``--csv`` (NAME: see ``csv_path``), ``--sizes`` (its default; see ``parse_sizes``) with
    ``--steps`` per batch, ``--repeats`` and ``--min-seconds`` [s]."""
    p = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawTextHelpFormatter)
    if device:
        p.add_argument("--device", default="cpu", help="Warp device (cpu, cuda, cuda:1, ...)")
    if quick:
        p.add_argument("--quick", action="store_true", help=quick)
    if out is not None:
        p.add_argument("--out", type=Path, default=HERE.parent / out,  # relative: to the repo
                       help="output folder")
    if csv_file:
        p.add_argument("--csv", type=Path, help=f"table as CSV (default: benchmarks/results/"
                                                 f"{csv_file}_<device>.csv)")
        p.set_defaults(csv_name=csv_file)
    if sizes:
        p.add_argument("--sizes", type=parse_sizes, default=sizes, help="meshes: NXxNY,...")
        p.add_argument("--steps", type=int, default=steps, help="steps per timed batch")
        p.add_argument("--repeats", type=int, default=repeats, help="timed batches (at least)")
        p.add_argument("--min-seconds", type=float, default=0.0,
                       help="time batches until this much wall time [s] has passed")
    return p


def table_run(args, device, title: str, head: str, rows_of, line) -> list[dict]:
    """Print title, head and ``line(row)`` of each row of ``rows_of(label, nx, ny)`` (dicts) per
    mesh of ``args.sizes``; write them all to ``csv_path(args, device)`` and return them."""
    print(f"{title}\n{head}")
    rows = []
    for size in args.sizes:
        rows += (new := rows_of(*size))
        print("\n".join(map(line, new)), flush=True)
    print(f"wrote {write_csv(csv_path(args, device), rows, device=device)}")
    return rows
