"""A cantilever built and stepped from Python, without a scene file, written to USD.

The Warp-examples shape: ``class Example`` with ``__init__`` (a ``ModelBuilder`` makes the model:
a 3 m × 0.5 m StVK beam clamped on the left, under gravity), ``step`` (one output frame of
symplectic-Euler steps in your own loop, the two states swapped the Newton way, graph-captured on
CUDA and CPU) and ``render`` (the frame into a USD stage). Half-way through, a script-applied
upward force (a ``Control``) lifts the tip. At the end it prints the tip displacement, the peak von
Mises stress from the model's own law (``eval_fields``) and where the stage went.

    python examples/example_cantilever.py [--device cpu] [--num-frames 100] [--out out/example]
"""

import argparse
from pathlib import Path

import numpy as np
import warp as wp

import warp_fvm as wf
from warp_fvm.io.usd import UsdWriter


class Example:
    def __init__(self, *, device=None, cells=(24, 4), out: Path | None = None,
                 frame_steps: int = 20):
        mesh = wf.rectangle(3.0, 0.5, cells=cells, origin=(0.0, -0.25), diagonal="alternate")
        material = wf.StVK(young=5.0e7, poisson=0.3, density=500.0)
        builder = wf.ModelBuilder(mesh, material, precision="float32", gravity=(0.0, -9.81))
        builder.fix("left")
        self.model = builder.finalize(device)
        self.solver = wf.SymplecticEuler(self.model)
        self.dt = 0.5 * self.solver.critical_dt()  # half the predicted stable step [s]
        self.frame_steps = frame_steps
        self.state_0, self.state_1 = self.model.state(), self.model.state()
        # A force a script sets between steps (see lift), spread over the tip vertices.
        self.control = self.model.control()
        self.tip = mesh.side_vertices("right")
        self.frame = 0
        self.graph = None
        self.usd = None
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            self.usd = UsdWriter(out / "cantilever.usd", "cantilever", mesh.triangles,
                                 frames_per_second=1.0 / (self.dt * frame_steps))

    def lift(self, newtons: float) -> None:
        """Set the control force: ``newtons`` upward in total on the tip vertices."""
        force = np.zeros((self.model.vertex_count, 2), dtype=np.float32)
        force[self.tip, 1] = newtons / len(self.tip)
        self.control.set_force(force)

    def simulate(self) -> None:
        for _ in range(self.frame_steps):
            self.solver.step(self.state_0, self.state_1, self.dt, self.control)
            self.state_0, self.state_1 = self.state_1, self.state_0

    def step(self) -> None:
        """Advance one output frame (``frame_steps`` steps, an even number: the graph starts
        and ends in the same state buffer)."""
        if self.graph is None:
            with wp.ScopedCapture(device=self.model.device) as capture:
                self.simulate()
            self.graph = capture.graph
        wp.capture_launch(self.graph)
        self.frame += 1

    def render(self) -> None:
        """Write the current frame into the USD stage (if any)."""
        if self.usd is None:
            return
        x = self.state_0.x.numpy()
        v = self.state_0.v.numpy()
        psi = wf.eval_fields(self.model, self.state_0).energy
        step = self.frame * self.frame_steps
        self.usd.add_frame(self.frame, step * self.dt, step, x, v, psi)

    def tip_displacement(self) -> np.ndarray:
        """Mean displacement of the tip vertices [m]."""
        x = self.state_0.x.numpy()[self.tip]
        return (x - self.model.rest[self.tip]).mean(axis=0)


def main(argv=None) -> Example:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cpu", help="Warp device (default: cpu)")
    p.add_argument("--num-frames", type=int, default=100, help="output frames (default: 100)")
    p.add_argument("--cells", type=int, nargs=2, default=(24, 4), metavar=("NX", "NY"))
    p.add_argument("--out", type=Path, default=Path("out/example"), help="output folder")
    args = p.parse_args(argv)
    wf.quiet()
    example = Example(device=args.device, cells=tuple(args.cells), out=args.out)
    example.render()
    for k in range(args.num_frames):
        if k == args.num_frames // 2:
            example.lift(3000.0)  # a new force: Control arrays are read on every replay
        example.step()
        example.render()
    example.usd.close()
    u = example.tip_displacement()
    fields = wf.eval_fields(example.model, example.state_0)
    print(f"{args.num_frames} frames of {example.frame_steps} steps, dt = {example.dt:.3g} s: "
          f"tip displacement ({u[0]:.4g}, {u[1]:.4g}) m, peak von Mises "
          f"{fields.von_mises.max():.4g} Pa; wrote {example.usd.path}")
    return example


if __name__ == "__main__":
    main()
