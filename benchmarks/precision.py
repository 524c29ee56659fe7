"""Precision study: energy drift and step cost of float32, mixed and float64 (docs/precision.md).

Drift: the CSM beam (0.35 m × 0.02 m, StVK, μ = 0.5 MPa, ν = 0.4, ρ = 1000 kg/m³, plane strain,
g = 2 m/s², clamped on the left, 140 × 10 cells) from rest, dt = 1e-5 s, in place (x 0.25…0.6 m)
and moved by (1000 m, −500 m): the drift of K + U + G [J] against the largest K + U, the round-off
heat ``core/roundoff.py`` predicts, the probe u_y [m] and the checks. Cost: one explicit step [µs]
(graph replay). Writes ``<out>_drift.csv``, ``<out>_cost_<device>.csv``, ``<out>_drift.png``.
"""

import dataclasses
import time
from pathlib import Path

import numpy as np
import warp as wp

import harness
from warp_fvm import Simulation, load_scene, parse_scene
from warp_fvm.core.precision import PRECISIONS as NAMED, Precision

PRECISIONS = {"float32": NAMED["float32"], "mixed": NAMED["mixed"],  # mixed_acc64: float64 sums
              "mixed_acc64": Precision("mixed_acc64", wp.float64, wp.float32,
                                       accumulate=wp.float64),
              "float64": NAMED["float64"]}
OFFSETS = ((0.0, 0.0), (1000.0, -500.0))
DRIFT = harness.Table(("precision", -12, ""), ("offset", 14, ""), ("steps", 7, "d"),
                      ("max K+U [J]", 12, ".4g"), ("drift [J]", 11, ".3e"),
                      ("drift/maxKU", 11, ".3e"), ("predicted", 10, ".3e"),
                      ("probe uy", 11, ".5g"), ("check", -1, ""))
DRIFT_KEYS = ("steps", "max_k_plus_u", "drift", "relative_drift", "predicted_heat", "probe_uy",
              "check")  # the DRIFT columns after precision and offset


def beam_scene(offset, duration: float, cells=(140, 10)) -> dict:
    """The CSM beam (module docstring) moved by ``offset`` [m], ``duration`` [s] long."""
    return {"name": "csm_beam",
            "mesh": {"shape": "rectangle", "length": 0.35, "height": 0.02, "diagonal": "alternate",
                     "origin": [0.25 + offset[0], 0.19 + offset[1]], "cells": list(cells)},
            "material": {"young": 1.4e6, "poisson": 0.4, "density": 1000.0},
            "time": {"dt": 1e-5, "duration": duration, "output_every": 1000},
            "gravity": {"acceleration": [0.0, -2.0]}, "fixed": [{"side": "left"}],
            "probe": {"point": [0.6 + offset[0], 0.2 + offset[1]]}}


def drift_row(name: str, offset, duration: float, device: str, cells) -> dict:
    """One drift run's CSV row (energies [J], u_y [m], wall time [s]) with, for the plot, the
    change of the total energy ``series`` [J] at each output frame's ``times`` [s]."""
    scene = parse_scene(beam_scene(offset, duration, cells))
    sim = Simulation(dataclasses.replace(scene, precision=PRECISIONS[name]), device)
    frames = [sim.diagnostics()]
    start = time.perf_counter()
    more, exc = harness.run_checked(sim, scene.time.output_every, lambda frame: frame)
    wall = time.perf_counter() - start
    frames += more
    failure = str(exc)[:80] if exc else ""
    series = np.array([f.total for f in frames]) - frames[0].total
    mech, last = max(f.kinetic + f.elastic for f in frames), frames[-1]
    return {"precision": name, "offset_x": offset[0], "offset_y": offset[1], "steps": last.step,
            "max_k_plus_u": mech, "drift": series[-1], "max_excess": float(np.max(series)),
            "relative_drift": series[-1] / mech,
            "predicted_heat": last.step * float(sim.round_off.heat_per_step[0]),
            "probe_uy": last.probe_uy, "check": failure or "pass", "wall_s": wall,
            "series": series, "times": np.array([f.time for f in frames])}


def step_cost(name: str, cells, device: str, min_time: float) -> float:
    """Best time of one explicit step [µs] by graph replay of 100-step batches."""
    scene = load_scene("cantilever_traction", [f"mesh.cells={list(cells)}", "time.dt=1e-7",
                                               "time.duration=1.0"])
    sim = Simulation(dataclasses.replace(scene, precision=PRECISIONS[name]), device)
    batch = harness.synced(lambda: sim.step(100), sim.device)  # the warm-up call captures
    return 1e6 * harness.time_batch(batch, 1, min_seconds=min_time, best=True) / 100


def plot(path: Path, rows: list[dict]) -> None:
    """|total energy change| / max(K + U) of each drift row over time."""
    fig, ax = harness.figure(figsize=(8, 4.5), layout="constrained")
    for r in rows:
        ax.semilogy(r["times"][1:], np.abs(r["series"][1:]) / r["max_k_plus_u"] + 1e-16,
                    "-" if r["offset_x"] == 0 else "--",
                    label=f"{r['precision']}, offset ({r['offset_x']:g}, {r['offset_y']:g}) m")
    ax.set(xlabel="time [s]", ylabel="|total − total(0)| / max(K + U)",
           title="CSM beam under gravity from rest, dt = 1e-5 s")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=100)


def main(argv=None) -> None:
    p = harness.parser(__doc__.split("\n")[0], quick="0.3 s of beam time, small meshes")
    p.add_argument("--sizes", help="cost meshes NXxNY,... (default 14x4,200x50; CUDA: 1M, 2M too)")
    p.add_argument("--out", type=Path, default=harness.RESULTS / "precision")
    a = p.parse_args(argv)
    device = harness.init_device(a.device)
    out = lambda suffix: a.out.with_name(a.out.name + suffix)  # noqa: E731
    duration, cells = (0.3, (70, 5)) if a.quick else (3.0, (140, 10))
    rows = [drift_row(n, o, duration, a.device, cells) for o in OFFSETS for n in PRECISIONS]
    print(DRIFT.header())
    for r in rows:
        print(DRIFT.row(r["precision"], str((r["offset_x"], r["offset_y"])),
                        *(r[k] for k in DRIFT_KEYS)))
    columns = [k for k in rows[0] if k not in ("series", "times")]  # those for the plot
    harness.write_csv(out("_drift.csv"), rows, columns, device=device)
    plot(out("_drift.png"), rows)
    sizes = a.sizes or "14x4,200x50" + ("" if a.quick or device.is_cpu else ",708x708,1000x1000")
    table = harness.Table(("cells", 10, ""), ("triangles", 10, "d"),
                          *((n, 12, ".2f") for n in PRECISIONS), (" mixed/float32", -1, ""))
    print(f"\nstep cost [µs] on {device.name if device.is_cuda else 'cpu'}\n{table.header()}")
    cost = []
    for label, nx, ny in harness.parse_sizes(sizes):
        us = {n: step_cost(n, (nx, ny), a.device, 0.2 if a.quick else 1.0) for n in PRECISIONS}
        cost.append({"cells": label, "triangles": 2 * nx * ny, **{f"{n}_us": us[n] for n in us},
                     "mixed_over_float32": us["mixed"] / us["float32"]})
        print(table.row(label, 2 * nx * ny, *us.values(), f" {us['mixed'] / us['float32']:.2f}"))
    harness.write_csv(out(f"_cost_{'cpu' if device.is_cpu else 'cuda'}.csv"), cost, device=device)


if __name__ == "__main__":
    main()
