"""Turek & Hron's CSM3 benchmark: the problem, its mesh files, one run and the estimator
(docs/validation.md, section 6: the estimator's window, its errors and what the timings cover).

The beam clamped on the cylinder's arc (mesh side ``arc``, written by ``make_csm3.py``), StVK in
plane strain under gravity from rest, undamped; ``PAPER``: the published tip A mean ± amplitude
and frequency; ``error`` = max(|A_y/A_ref − 1|, |f/f_ref − 1|) (targets 0.3 %, 0.5 %). ``wall_s``:
the stepping loop (probe reads, failure checks); ``setup_s``: scene, mesh file, critical step [s].
"""

import functools
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import warp as wp

from warp_fvm import Simulation, SimulationFailure, parse_scene
from warp_fvm.core.stability import critical_dt
from warp_fvm.io.scene_build import scene_omega_max

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "warp_fvm" / "scenes" / "meshes"))  # make_csm3.py
sys.path.insert(0, str(Path(__file__).resolve().parent))
import make_csm3  # noqa: E402
import peaks  # noqa: E402

MU, POISSON, DENSITY, GRAVITY = 0.5e6, 0.4, 1000.0, 2.0  # Pa, -, kg/m³, m/s²
YOUNG = 2.0 * MU * (1.0 + POISSON)  # 1.4e6 Pa
PAPER = {"uy_mean": -63.607e-3, "uy_amplitude": 65.160e-3, "ux_mean": -14.305e-3,
         "ux_amplitude": 14.305e-3, "frequency": 1.0995}  # m, Hz
SAMPLE = 1e-3  # s between probe samples
CHECK_EVERY = 0.1  # s between failure checks
PERIOD_GUESS = 1.0 / PAPER["frequency"]  # s: how long to run (with margin) for K minima


@dataclass(frozen=True)
class Config:
    """One CSM3 run: nx × ny cells, strain scheme, integrator, precision, dt / critical step."""

    nx: int
    ny: int
    scheme: str = "edge"
    method: str = "symplectic_euler"
    precision: str = "mixed"
    factor: float = 0.9
    diagonal: str = "right"

    @property
    def cells(self) -> str:
        return f"{self.nx}x{self.ny}"


@functools.cache
def _mesh_dir() -> Path:
    """The temporary folder of this process's mesh files (made at the first mesh, not at import)."""
    return Path(tempfile.mkdtemp(prefix="csm3_meshes_"))


def scene_dict(c: Config, dt: float = 1e-5, duration: float = 2.0) -> dict:
    """The scene of ``scenes/csm3.toml`` for configuration ``c`` (step dt [s], duration [s]), its
    .msh written once per process into a temporary folder."""
    mesh = _mesh_dir() / f"csm3_{c.cells}_{c.diagonal}.msh"
    if not mesh.exists():
        make_csm3.write_msh(mesh, c.nx, c.ny, c.diagonal)
    return {"name": "csm3", "precision": c.precision, "mesh": {"path": str(mesh)},
            "scheme": {"strain": c.scheme},
            "material": {"model": "stvk", "young": YOUNG, "poisson": POISSON, "density": DENSITY,
                         "plane": "strain"},
            "time": {"dt": dt, "duration": duration, "output_every": 10},
            "integrator": {"method": c.method}, "gravity": {"acceleration": [0.0, -GRAVITY]},
            "fixed": [{"side": "arc"}], "probe": {"point": list(make_csm3.TIP_POINT)}}


def estimate(t: np.ndarray, ux: np.ndarray, uy: np.ndarray, periods: int = 1,
             first: int = 0) -> dict:
    """``peaks.swing`` of u_y and ``peaks.companion`` of u_x [m] at times t [s]: frequency [Hz],
    means and amplitudes [m] over ``periods`` periods from the ``first`` minimum (NaN: too few)."""
    y = peaks.swing(t, uy, periods=periods, first=first)
    x = peaks.companion(t, ux, y)
    return {"t_first": y.t_first, "t_last": y.t_last, "frequency": y.frequency,
            "uy_mean": y.mean, "uy_amplitude": y.amplitude, "uy_min": y.low, "uy_max": y.high,
            "ux_mean": x.mean, "ux_amplitude": x.amplitude}


def errors(est: dict) -> dict:
    """Relative errors against the paper, and ``error`` = max(|amplitude|, |frequency|)."""
    e = {f"{k}_error": est[k] / PAPER[k] - 1.0 for k in PAPER}
    e["error"] = max(abs(e["uy_amplitude_error"]), abs(e["frequency_error"]))
    return e


def run(c: Config, device: str = "cpu", periods: int = 1, duration: float | None = None) -> dict:
    """Run configuration c from rest until ``periods`` + 1 minima of u_y (or for ``duration`` s)
    and return the history (t, ux, uy [m]), the estimates, their errors and the timings [s]."""
    start = time.perf_counter()
    limit = critical_dt(scene_omega_max(parse_scene(scene_dict(c))), c.method)
    every = max(1, int(np.ceil(SAMPLE / (c.factor * limit) - 1e-9)))
    total = duration if duration is not None else (periods + 0.6) * PERIOD_GUESS * 1.05
    dt = SAMPLE / every
    sim = Simulation(parse_scene(scene_dict(c, dt, total)), device)
    build = time.perf_counter() - start
    out = sample_tip(sim, every, total, periods if duration is None else None)
    out["setup_s"] += build
    return {"dt_over_limit": dt / limit, **out}


def sample_tip(sim, every: int, total: float, periods: int | None = 1) -> dict:
    """Step ``sim`` by ``every`` steps per tip sample (a failure check every ``CHECK_EVERY`` s)
    until ``periods`` + 1 minima of u_y (None: ``total`` s): history, estimates, errors, timings."""
    start = time.perf_counter()
    v = sim.probes[0].vertices[0]
    X = sim.model.rest[v]
    samples = int(np.ceil(total / (every * sim.dt) - 1e-9))
    check = max(1, int(round(CHECK_EVERY / (every * sim.dt))))
    t, u = np.zeros(samples + 1), np.zeros((samples + 1, 2))
    sim.check(sim.diagnostics())
    failure, n, setup = "", 0, time.perf_counter() - start
    start = time.perf_counter()
    try:
        for n in range(1, samples + 1):
            sim.step(every)
            t[n], u[n] = sim.time, sim.state.x[v:v + 1].numpy()[0] - X
            if n % check == 0:
                sim.check(sim.diagnostics())
            if periods is not None and n % 5 == 0 and t[n] >= periods * 0.9 * PERIOD_GUESS:
                y = u[:n + 1, 1]  # enough once it holds periods + 1 minima of the swing
                low = peaks.extrema(t[:n + 1], y, "min")[:, 1] < 0.5 * (y.max() + y.min())
                if np.sum(low) > periods:
                    break
        sim.check(sim.diagnostics())  # the samples since the last check: a late blow-up
        wp.synchronize_device(sim.device)
    except SimulationFailure as exc:
        failure = str(exc)[:120]
    wall = time.perf_counter() - start
    t, u = t[:n + 1], u[:n + 1]
    if not failure and not np.isfinite(u).all():
        failure = f"non-finite tip sample at t = {t[~np.isfinite(u).all(axis=1)][0]:.3f} s"
    est = estimate(t, u[:, 0], u[:, 1], periods or 1) if not failure else estimate(t[:0], [], [])
    if not failure and not np.isfinite([est["frequency"], est["uy_amplitude"]]).all():
        failure, est = "no whole period of u_y in the samples", estimate(t[:0], [], [])
    return {"t": t, "ux": u[:, 0], "uy": u[:, 1], "dt": sim.dt, "steps": sim.step_count,
            "simulated": sim.time, "triangles": sim.model.triangle_count, "wall_s": wall,
            "setup_s": setup, "failure": failure, **est, **errors(est)}


def warm_up(device: str, schemes=("edge", "triangle")) -> None:
    """Compile (or load from Warp's cache) the kernels of each scheme before anything is timed."""
    for scheme in schemes:
        run(Config(10, 2, scheme), device, duration=0.01)
