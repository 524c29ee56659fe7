"""CSM3 (Turek & Hron) in the speed–accuracy study (``pareto.py``).

Each candidate is one run of ``validation/csm3_problem.run``: from release until the end of the
first whole period of u_y(A) (the estimator of ``csm3_problem``), sampled every 1 ms. Its error
is max(|amplitude error|, |frequency error|) of u_y(A) against the paper, its cost the wall
time of the whole run [s] (stepping, probe reads, failure checks; the first sample, with the
graph capture, included; the model's construction excluded), the targets of issue 16 being
"≤ 10 s on the 2-core CPU, ≤ 1 s on one H100".

Candidates: the edge scheme on right-diagonal meshes from 70 × 4 to 280 × 16 cells (n_x from
17.5 n_y down to 8.75 n_y: the beam's length needs fewer cells than its thickness), the triangle
scheme on 70 × 4, 140 × 8 and 280 × 16; symplectic Euler and velocity Verlet at 0.9 × their
critical step in float32 and mixed precision, and on two meshes also rk4, float64 and a
0.5 × step.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent / "validation"))
import csm3_problem  # noqa: E402
from csm3_problem import Config  # noqa: E402

BUDGET = {"cpu": 10.0, "cuda": 1.0}  # s: the wall-time targets per device kind
EDGE_MESHES = ((70, 4), (70, 6), (100, 6), (70, 8), (100, 8), (140, 8), (100, 10), (140, 10),
               (140, 12), (200, 12), (280, 16))
TRIANGLE_MESHES = ((70, 4), (140, 8), (280, 16))
WIDE = ((100, 8), (140, 8))  # meshes that also get rk4, float64 and a smaller step
LARGE = 4000  # triangles above which only the two cheapest kinds run


def candidates(quick: bool) -> list[Config]:
    if quick:
        return [Config(70, 4, "edge"), Config(70, 4, "edge", precision="float32"),
                Config(70, 4, "triangle")]
    out = []
    for scheme, meshes in (("edge", EDGE_MESHES), ("triangle", TRIANGLE_MESHES)):
        for nx, ny in meshes:
            kinds = [("symplectic_euler", "mixed", 0.9), ("symplectic_euler", "float32", 0.9)]
            if 2 * nx * ny <= LARGE:
                kinds.append(("verlet", "mixed", 0.9))
            if scheme == "edge" and (nx, ny) in WIDE:
                kinds += [("verlet", "float32", 0.9), ("rk4", "mixed", 0.9),
                          ("symplectic_euler", "float64", 0.9),
                          ("symplectic_euler", "mixed", 0.5)]
            out += [Config(nx, ny, scheme, m, p, f) for m, p, f in kinds]
    return out


def row_of(r: dict, device: str) -> dict:
    """A row of ``pareto.COLUMNS`` for the CSM3 result r."""
    c = r["config"]
    return dict(load="csm3", device=device, scheme=c.scheme, method=c.method,
                precision=c.precision, ny=c.ny, cells=c.cells, triangles=r["triangles"],
                dt=r["dt"], factor=c.factor, dt_over_limit=r["dt_over_limit"],
                dt_over_se_limit=float("nan"), steps=r["steps"], wall_s=r["wall_s"],
                wall_per_simulated_s=r["wall_s"] / r["simulated"] if r["simulated"] else np.nan,
                cost=r["wall_s"], rms_error_m=float("nan"),
                relative_error=r["error"] if not r["failure"] else float("nan"),
                uy_amplitude_error=r["uy_amplitude_error"], frequency_error=r["frequency_error"],
                uy_mean_error=r["uy_mean_error"], newton_per_step=float("nan"),
                failure=r["failure"], nx=c.nx, diagonal=c.diagonal)


def study(device: str, quick: bool = False, log=print) -> list[dict]:
    """The rows of every CSM3 candidate."""
    csm3_problem.warm_up(device)
    rows = []
    for c in candidates(quick):
        rows.append(row_of(csm3_problem.run(c, device), device))
        r = rows[-1]
        log(f"  csm3 {c.scheme:8s} {c.cells:>7s} {c.method:17s} {c.precision:7s} "
            f"{c.factor:.2f}: amplitude {100 * r['uy_amplitude_error']:+.2f} %, frequency "
            f"{100 * r['frequency_error']:+.2f} %, {r['wall_s']:.2f} s {r['failure']}")
    return rows


def rerun(row: dict, device: str) -> dict:
    """The same configuration run again (a fresh simulation): its row."""
    nx = int(row["nx"]) if "nx" in row else int(str(row["cells"]).split("x")[0])
    c = Config(nx, int(row["ny"]), row["scheme"], row["method"], row["precision"],
               float(row["factor"]), row.get("diagonal", "right"))
    return row_of(csm3_problem.run(c, device), device)


def within_budget(rows: list[dict], device: str) -> list[dict]:
    """The most accurate CSM3 row whose cost is within the device's budget (as a list of at
    most one)."""
    budget = BUDGET["cuda" if str(device).startswith("cuda") else "cpu"]
    ok = [r for r in rows if r["load"] == "csm3" and r["cost"] <= budget and not r["failure"]
          and np.isfinite(r["relative_error"])]
    return [min(ok, key=lambda r: r["relative_error"])] if ok else []
