"""Run-to-run determinism and its cost per assembly mode (``MODES``): ``free_compressed``
(float32, dt = 0.5 × the critical step at rest) run twice per mode, the final positions compared
bit for bit. Step time: 100-step batches replayed from a graph, the first excluded, the median of
the others (≥ 1), the faster run.
"""

import numpy as np

import harness
from warp_fvm import Simulation, load_scene

TABLE = harness.Table(("mode", 24, ""), ("repeats equal", 14, ""), ("max |dx| [m]", 13, ".3e"),
                      ("us/step", 9, ".2f"))
MODES = {"atomic": (False, "atomic"),  # label: (deterministic, assembly); float atomics
         "atomic + deterministic": (True, "atomic"),  # Warp's RUN_TO_RUN mode
         "gather": (False, "gather")}  # one fused kernel, fixed summation order


def run(device, cells, steps, deterministic, assembly, batch=100):
    """Final positions [m] after max(steps, 2 batch) steps, and the time per step [s]."""
    scene = load_scene("free_compressed", [f"mesh.cells=[{cells[0]},{cells[1]}]", 'time.dt="auto"',
                                           "integrator.safety=0.5", "time.duration=1e3"])
    sim = Simulation(scene, device, deterministic=deterministic, assembly=assembly)
    per_batch = harness.time_batch(harness.synced(lambda: sim.step(batch), device),
                                   max(1, steps // batch - 1))
    return sim.positions(), per_batch / batch


def main():
    p = harness.parser(__doc__)
    p.add_argument("--cells", type=harness.parse_sizes, default="200x50")
    p.add_argument("--steps", type=int, default=2000)
    a = p.parse_args()
    device = harness.init_device(a.device)
    size, *cells = a.cells[0]
    print(f"device {harness.describe(device)}, cells {size}, {a.steps} steps\n{TABLE.header()}")
    for label, mode in MODES.items():
        (x1, t1), (x2, t2) = (run(device, cells, a.steps, *mode) for _ in range(2))
        print(TABLE.row(label, str(np.array_equal(x1, x2)), np.abs(x1 - x2).max(),
                        1e6 * min(t1, t2)))


if __name__ == "__main__":
    main()
