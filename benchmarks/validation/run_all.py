"""Regenerate every table and figure of docs/validation.md.

    python benchmarks/validation/run_all.py [--quick] [--out docs]

Runs beam.py, convergence.py and energy.py in turn (CPU, float64) and prints their tables; about
7.5 minutes on the 2-core development machine (--quick: about a minute, coarse meshes only).
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import beam  # noqa: E402
import convergence  # noqa: E402
import energy  # noqa: E402


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    for module in (beam, convergence, energy):
        start = time.perf_counter()
        print(f"== {Path(module.__file__).name} {' '.join(argv)}", flush=True)
        module.main(argv)
        print(f"== {Path(module.__file__).name}: {time.perf_counter() - start:.0f} s\n", flush=True)


if __name__ == "__main__":
    main()
