"""Run-to-run determinism and its cost, per assembly mode, on one device.

    python benchmarks/determinism.py [--device cuda] [--cells 200x50] [--steps 2000]

Each mode runs the same scene twice from the same start (``free_compressed`` on a finer mesh,
float32, dt = 0.5 × the critical step at rest) and compares the final positions bit for bit: ``atomic`` (scatter with float atomics,
the default), ``atomic + deterministic`` (Warp's DeterministicMode.RUN_TO_RUN) and ``gather``
(one fused kernel, fixed summation order). Prints whether the repeats agree, their largest
difference, and the step time of each mode (graph replay, warm-up excluded).
"""

import argparse
import time

import numpy as np
import warp as wp

from warp_fvm import Simulation, load_scene
from warp_fvm import quiet as quiet_warp


def run(device, cells, steps, deterministic, assembly, batch=100):
    """Final positions after ``steps`` steps, and the median time per step of the batches."""
    nx, ny = cells
    scene = load_scene("free_compressed", [f"mesh.cells=[{nx},{ny}]", 'time.dt="auto"',
                                           "integrator.safety=0.5",
                                           "time.duration=1e3"])
    sim = Simulation(scene, device, deterministic=deterministic, assembly=assembly)
    times = []
    for _ in range(steps // batch):  # the first batch compiles and captures the graph
        start = time.perf_counter()
        sim.step(batch)
        wp.synchronize_device(device)
        times.append(time.perf_counter() - start)
    return sim.positions(), float(np.median(times[1:])) / batch


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--cells", default="200x50")
    p.add_argument("--steps", type=int, default=2000)
    a = p.parse_args()
    quiet_warp()
    wp.init()
    cells = tuple(int(c) for c in a.cells.split("x"))
    print(f"device {a.device} ({wp.get_device(a.device).name}), cells {a.cells}, {a.steps} steps")
    print(f"{'mode':>24} {'repeats equal':>14} {'max |dx| [m]':>13} {'us/step':>9}")
    for label, det, assembly in (("atomic", False, "atomic"),
                                 ("atomic + deterministic", True, "atomic"),
                                 ("gather", False, "gather")):
        x1, t1 = run(a.device, cells, a.steps, det, assembly)
        x2, t2 = run(a.device, cells, a.steps, det, assembly)
        same = np.array_equal(x1, x2)
        print(f"{label:>24} {str(same):>14} {np.abs(x1 - x2).max():>13.3e} "
              f"{1e6 * min(t1, t2):>9.2f}")


if __name__ == "__main__":
    main()
