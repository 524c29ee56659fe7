"""Time integrators: stability limits, orders of the energy error, drift, implicit methods."""

import numpy as np
import pytest

from conftest import SCENES, beam
from warp_fvm import Simulation, SimulationFailure, load_scene, parse_scene
from warp_fvm.cli import main
from warp_fvm.core.stability import critical_dt
from warp_fvm.io.scene_build import resolve, scene_omega_max

EXPLICIT = ["symplectic_euler", "verlet", "rk4"]


def vibrating(method="symplectic_euler", **time):
    """A small clamped beam set vibrating by an initial velocity (no loads), float64."""
    data = beam(mesh__cells=[8, 3], initial={"velocity": [0.0, -0.5]},
                integrator={"method": method})
    data["time"] = dict({"dt": 1e-3, "duration": 1.0, "output_every": 100}, **time)
    return data


def totals(sim, frames, every):
    out = []
    for _ in range(frames):
        sim.step(every)
        frame = sim.diagnostics()
        sim.check(frame)
        out.append(frame.total)
    return np.array(out)


@pytest.mark.parametrize("method", EXPLICIT)
def test_explicit_stable_below_and_detected_above_the_predicted_limit(method, cpu):
    dt_c = critical_dt(scene_omega_max(parse_scene(vibrating())), method)
    stable = Simulation(parse_scene(vibrating(method, dt=0.5 * dt_c, duration=1e4 * dt_c)), cpu)
    e = totals(stable, 100, 100)  # 10,000 steps
    assert np.isfinite(e).all() and np.ptp(e) < 0.2 * stable.diagnostics().kinetic + 1.0
    unstable = Simulation(parse_scene(vibrating(method, dt=1.5 * dt_c, duration=1e4 * dt_c)), cpu)
    with pytest.raises(SimulationFailure, match="non-finite|energy growth|inverted"):
        totals(unstable, 100, 100)


def test_unstable_run_exits_3(tmp_path, capsys):
    code = main(["run", str(SCENES / "free_compressed.toml"), "--out", str(tmp_path / "o"),
                 "--no-usd", "--set", "time.dt=0.0075", "--set", "time.duration=2"])
    err = capsys.readouterr().err
    assert code == 3 and "exceeds the predicted critical step" in err
    assert "simulation failed at step" in err


def _energy_band(method, dt, cpu, duration=0.4):
    data = vibrating(method, dt=dt, duration=duration, output_every=1)
    sim = Simulation(parse_scene(data), cpu)
    return np.ptp(totals(sim, int(round(duration / dt)), 1))


@pytest.mark.parametrize("method, order", [("symplectic_euler", 1), ("verlet", 2)])
def test_order_of_the_energy_error(method, order, cpu):
    """Halving dt shrinks the total-energy fluctuation by 2^order."""
    coarse, fine = _energy_band(method, 1e-3, cpu), _energy_band(method, 5e-4, cpu)
    assert np.log2(coarse / fine) == pytest.approx(order, abs=0.3)


def test_rk4_drifts_symplectic_does_not(cpu):
    """RK4's energy decays steadily (every frame below the one before); symplectic Euler's
    oscillates about its mean with no trend."""
    dt = 0.5 * critical_dt(scene_omega_max(parse_scene(vibrating())), "rk4")
    e = {}
    for method in ("rk4", "symplectic_euler"):
        sim = Simulation(parse_scene(vibrating(method, dt=dt, duration=2e4 * dt)), cpu)
        e[method] = totals(sim, 200, 100)
    rk4, se = e["rk4"], e["symplectic_euler"]
    assert (np.diff(rk4) < 0).all() and (rk4[0] - rk4[-1]) / rk4[0] > 0.005
    assert (np.diff(se) > 0).sum() > 50  # goes up as often as down
    slope = np.polyfit(np.arange(len(se)), se, 1)[0] * len(se)
    assert abs(slope) < 0.5 * (rk4[0] - rk4[-1])


def test_implicit_euler_bounded_at_50x_the_explicit_limit(cpu):
    dt = 50 * critical_dt(scene_omega_max(parse_scene(vibrating())))
    data = vibrating("implicit_euler", dt=dt, duration=40 * dt, output_every=2)
    sim = Simulation(parse_scene(data), cpu)
    e = totals(sim, 20, 2)
    assert np.isfinite(e).all() and (np.diff(e) <= 1e-9 * abs(e[0])).all()  # never gains
    assert e[-1] < 0.5 * e[0]  # dissipative
    assert sim.integrator.stats.worst_residual < 1e-6


def test_implicit_midpoint_conserves_linear_energy(cpu):
    dt = 20 * critical_dt(scene_omega_max(parse_scene(vibrating())))
    data = vibrating("implicit_midpoint", dt=dt, duration=30 * dt, output_every=1)
    data["material"]["model"] = "linear"
    data["integrator"]["tolerance"] = 1e-12
    sim = Simulation(parse_scene(data), cpu)
    e = totals(sim, 30, 1)
    assert np.ptp(e) < 1e-8 * abs(e[0])


def test_neo_hookean_survives_crush_where_stvk_fails(cpu):
    scene = load_scene(SCENES / "crush.toml", ["time.duration=0.3"])
    stvk = Simulation(scene, cpu)
    with pytest.raises(SimulationFailure, match="inverted"):
        totals(stvk, 30, 10)
    nh = Simulation(load_scene(SCENES / "crush.toml", ["time.duration=0.3",
                                                         'material.model="neo_hookean"']), cpu)
    assert np.isfinite(totals(nh, 30, 10)).all()


def test_auto_dt(cpu):
    scene = resolve(parse_scene(vibrating(dt="auto")))
    dt_c = critical_dt(scene_omega_max(parse_scene(vibrating())))
    assert scene.dt_auto and scene.time.dt == pytest.approx(0.9 * dt_c)
    rk = resolve(parse_scene(vibrating("rk4", dt="auto")))
    assert rk.time.dt == pytest.approx(0.9 * np.sqrt(2) * dt_c)
    from warp_fvm import SceneError

    with pytest.raises(SceneError, match="explicit step"):
        parse_scene(vibrating("implicit_euler", dt="auto"))
