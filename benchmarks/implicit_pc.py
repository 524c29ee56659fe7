"""Preconditioners of the implicit solvers: Krylov iterations and wall time per step, on the
CSM beam of ``precision.py`` (0.35 m × 0.02 m StVK, 2800 triangles, clamped, g = 2 m/s²) in
float64, implicit Euler at dt = 0.01 s (250 × the explicit limit), --steps (10) from rest, per
strain scheme (triangle, edge) and ``integrator.preconditioner`` (jacobi, fsai).
"""

import itertools
import time

import harness
from precision import beam_scene
from warp_fvm import Simulation, parse_scene

TABLE = harness.Table(("scheme", 9, ""), ("preconditioner", 15, ""), ("Newton/step", 12, ".2f"),
                      ("Krylov/step", 12, ".0f"), ("s/step", 9, ".3f"), ("probe uy [m]", 14, ".8f"))


def main():
    p = harness.parser(__doc__, csv_file="implicit_pc")
    p.add_argument("--steps", type=int, default=10)
    a = p.parse_args()
    device = harness.init_device(a.device)
    print(f"device {harness.describe(device)}; {a.steps} implicit Euler steps of dt = 0.01 s\n"
          + TABLE.header())
    rows = []
    for strain, pc in itertools.product(("triangle", "edge"), ("jacobi", "fsai")):
        beam = {k: v for k, v in beam_scene((0.0, 0.0), 1.0).items() if k != "probe"}
        scene = dict(beam, name="csm_implicit", precision="float64", scheme={"strain": strain},
                     time={"dt": 0.01, "duration": 1.0, "output_every": 1},
                     integrator={"method": "implicit_euler", "max_linear": 20000,
                                 "preconditioner": pc})
        sim = Simulation(parse_scene(scene), device)
        start = time.perf_counter()
        sim.step(a.steps)
        wall, st = (time.perf_counter() - start) / a.steps, sim.solver.stats
        row = dict(scheme=strain, preconditioner=pc, newton_per_step=st.newton / st.steps,
                   krylov_per_step=st.linear / st.steps, seconds_per_step=wall,
                   probe_uy=sim.diagnostics().probe_uy)
        rows.append(dict(**harness.device_fields(device), **row))
        print(TABLE.row(*row.values()), flush=True)
    print(f"wrote {harness.write_csv(harness.csv_path(a, device), rows, device=device)}")


if __name__ == "__main__":
    main()
