"""Regenerate every table and figure of docs/validation.md and docs/pareto.md for one device.

On the CPU: beam.py, convergence.py, energy.py, cook.py (float64, device-independent), csm3.py and
../pareto.py in turn (about an hour on the 2-core machine; --quick: minutes, a smoke test, not the
documented numbers). On a GPU (``--device cuda``): csm3.py and pareto.py, whose wall times depend
on the device (files ``csm3_<gpu>.*`` and ``pareto_<gpu>.*``, e.g. ``pareto_h100.md``).
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import beam  # noqa: E402
import harness  # noqa: E402
import convergence  # noqa: E402
import cook  # noqa: E402
import csm3  # noqa: E402
import energy  # noqa: E402
import pareto  # noqa: E402


def main(argv=None):
    p = harness.parser(__doc__, quick="coarse meshes and few candidates (minutes)", out="docs")
    p.add_argument("--no-pareto", action="store_true", help="skip the speed–accuracy study")
    a = p.parse_args(argv)
    shared = (["--quick"] if a.quick else []) + ["--out", str(a.out)]
    cpu_only = [] if a.device.startswith("cuda") else [beam, convergence, energy, cook]
    timed = [csm3] if a.no_pareto else [csm3, pareto]  # wall times depend on the device
    plan = [(m, shared) for m in cpu_only] + [(m, shared + ["--device", a.device]) for m in timed]
    total = time.perf_counter()
    for module, args in plan:
        start, name = time.perf_counter(), Path(module.__file__).name
        print(f"== {name} {' '.join(args)}", flush=True)
        module.main(args)
        print(f"== {name}: {time.perf_counter() - start:.0f} s\n", flush=True)
    print(f"== all: {(time.perf_counter() - total) / 60:.1f} min")


if __name__ == "__main__":
    main()
