"""Parameter scan: the largest tip deflection of the gravity cantilever against Young's modulus.

Each run is the built-in ``cantilever_gravity`` scene with ``material.young`` overridden (the same
as ``warp-fvm run --set material.young=...``), stepped through ``warp_fvm.Simulation``; the probe is
the middle of the free end. The beam starts straight and at rest, so it overshoots its static
shape: the reference line is twice the static tip deflection of a linear Euler–Bernoulli
cantilever under its own weight, 2 · w L⁴ / (8 E' I), with w = ρ g h, I = h³/12 and the
plane-strain modulus E' = E / (1 − ν²).

    python examples/tip_deflection_scan.py [--out tip_deflection.png] [--device cpu]
"""

import argparse

import numpy as np

import warp_fvm as wf
from warp_fvm import quiet as quiet_warp

YOUNG = [1.0e5, 1.25e5, 1.5e5, 2.0e5, 3.0e5, 4.0e5]  # Pa; much softer and a corner inverts


def peak_deflection(young: float, device: str, overrides=()) -> float:
    """Largest downward displacement of the probe [m] over the scene's duration."""
    scene = wf.load_scene("cantilever_gravity", [f"material.young={young!r}", *overrides])
    sim = wf.Simulation(scene, device)
    lowest = 0.0
    while sim.step_count < sim.total_steps:
        sim.step(scene.time.output_every)
        frame = sim.diagnostics()
        sim.check(frame)  # raises SimulationFailure for an inverted triangle
        lowest = min(lowest, frame.probe_uy)
    return -lowest


def beam_theory(young: float, scene) -> float:
    """Twice the static Euler-Bernoulli tip deflection [m] (a suddenly applied load)."""
    m, lo, hi = scene.material, scene.mesh.vertices.min(0), scene.mesh.vertices.max(0)
    length, h = hi - lo
    w = m.density * abs(scene.gravity[1]) * h  # weight per unit length [N/m]
    e_plane = young / (1.0 - m.poisson**2)
    return 2.0 * w * length**4 / (8.0 * e_plane * h**3 / 12.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="tip_deflection.png", help="picture to write")
    parser.add_argument("--device", default="cpu", help="Warp device (default: cpu)")
    parser.add_argument("--quick", action="store_true",
                        help="two moduli and 0.1 s each (a smoke test)")
    args = parser.parse_args()
    quiet_warp()  # no Warp banner
    scene = wf.load_scene("cantilever_gravity")
    moduli = YOUNG[:2] if args.quick else YOUNG
    overrides = ["time.duration=0.1"] if args.quick else []
    peaks = [peak_deflection(e, args.device, overrides) for e in moduli]
    for e, d in zip(moduli, peaks):
        print(f"E = {e:9.3g} Pa: peak tip deflection {d:.4f} m "
              f"(2x static beam theory {beam_theory(e, scene):.4f} m)")

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 4), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    fine = np.linspace(min(moduli), max(moduli), 100)
    ax.plot(fine, [beam_theory(e, scene) for e in fine], color="0.5", linestyle="--",
            label="2 × static Euler–Bernoulli")
    ax.plot(moduli, peaks, "o-", label="warp_fvm (StVK, 14 × 4 cells)")
    ax.set_xlabel("Young's modulus E [Pa]")
    ax.set_ylabel("peak tip deflection [m]")
    ax.set_title("cantilever under its own weight")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.savefig(args.out, dpi=100)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
