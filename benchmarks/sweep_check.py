"""Batched variants against each variant alone on one device: positions and diagnostics.

    python benchmarks/sweep_check.py [cuda|cpu]

On the CPU both agree bit for bit (tests/test_sweep.py); on CUDA the float atomics sum in a varying
order, so they agree to round-off. Recorded: benchmarks/results/sweep_rate_h100.txt.
"""
import sys, numpy as np, warp as wp
from warp_fvm import Simulation, load_scene
from warp_fvm.sim.sweep import BatchSimulation
from warp_fvm import quiet as quiet_warp

quiet_warp()
wp.init()
dev = wp.get_device(sys.argv[1] if len(sys.argv) > 1 else "cuda")
for prec in ("float64", "float32"):
    scenes = [load_scene("cantilever_traction", [f"precision={prec}", "time.duration=0.2", f"material.young={e}"])
              for e in (1e5, 1.5e5, 2e5)]
    b = BatchSimulation(scenes, dev)
    b.step(200)
    fb = b.diagnostics()
    x = b.positions()
    worst_x = worst_e = 0.0
    for i, s in enumerate(scenes):
        a = Simulation(s, dev); a.step(200); fa = a.diagnostics()
        o = b.model.vertex_offsets
        worst_x = max(worst_x, np.abs(x[o[i]:o[i+1]] - a.positions()).max())
        worst_e = max(worst_e, max(abs(p - q) / max(abs(q), 1e-30) for p, q in zip(fb[i].row()[2:], fa.row()[2:])))
    print(f"{dev} {prec}: batched vs alone after 200 steps: max |dx| = {worst_x:.3g} m, max rel diag diff = {worst_e:.3g}")
