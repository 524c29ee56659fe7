"""The failure check tells instability from round-off and from physics (sim/checks.py).

Each reproducer below was once a false alarm or a missed failure of the check that compared
the energy growth with the largest kinetic + elastic energy."""

import numpy as np
import pytest

from conftest import SCENES
from warp_fvm import OutputOptions, RunControl, Simulation, load_scene, parse_scene, run_scene
from warp_fvm.cli import main
from warp_fvm.io.scene_build import resolve, scene_omega_max
from warp_fvm.core.stability import critical_dt

F32 = 'precision="float32"'


def csm_beam(**over) -> dict:
    """The Turek–Hron CSM beam (0.35 m × 0.02 m at x 0.25…0.6 m, y 0.19…0.21 m, μ = 0.5 MPa,
    ν = 0.4, ρ = 1000 kg/m³, g = 2 m/s²), clamped on the left, released from rest."""
    scene = {"name": "csm_beam", "precision": "float32",
             "mesh": {"shape": "rectangle", "length": 0.35, "height": 0.02,
                      "origin": [0.25, 0.19], "cells": [70, 4], "diagonal": "alternate"},
             "material": {"young": 1.4e6, "poisson": 0.4, "density": 1000.0},
             "time": {"dt": 1e-5, "duration": 3e-3, "output_every": 1},
             "gravity": {"acceleration": [0.0, -2.0]}, "fixed": [{"side": "left"}]}
    scene.update(over)
    return scene


def _run(scene, tmp_path):
    return run_scene(scene, "cpu", None, outputs=OutputOptions(usd=False, plot=False),
                     control=RunControl(keep_frames=False))


def test_gravity_from_rest_far_from_the_origin_is_no_failure_in_float32(cpu, tmp_path):
    """K ≈ |G| ≈ ½ M g² t² is tiny at first, while storing x + Δt v in float32 heats the body:
    the round-off floor keeps the check quiet, at every output cadence."""
    scene = parse_scene(csm_beam())
    dt_c = critical_dt(scene_omega_max(scene))
    assert scene.time.dt < dt_c / 3
    result = _run(scene, tmp_path)
    assert result.failure is None and result.steps == 300


def test_fine_stiff_gravity_cantilever_is_no_failure_in_float32(cpu, tmp_path):
    scene = load_scene(SCENES / "cantilever_gravity.toml", [
        F32, "mesh.cells=[80,48]", "material.young=1e7", "time.dt=2e-5", "time.output_every=1",
        "time.duration=2e-4"])
    assert _run(scene, tmp_path).failure is None


@pytest.mark.parametrize("speed", [1e-3, 1e-4])
def test_free_body_translating_slowly_is_no_failure_in_float32(cpu, tmp_path, speed):
    scene = load_scene(SCENES / "free_compressed.toml", [
        F32, "initial.stretch=[1.0,1.0]", f"initial.velocity=[{speed},0.0]",
        "time.duration=8.5" if speed == 1e-3 else "time.duration=1.0"])
    assert _run(scene, tmp_path).failure is None


def test_tiny_traction_is_no_failure_in_float32(cpu, tmp_path):
    scene = load_scene(SCENES / "cantilever_traction.toml", [
        F32, "traction.0.value=[0.0,-0.1]", "time.duration=0.3"])
    assert _run(scene, tmp_path).failure is None


def test_slow_energy_growth_just_under_the_predicted_step_is_a_failure(cpu, tmp_path):
    """free_compressed at dt = 0.004 s (predicted critical 0.004934 s at rest, less for the
    compressed body) gains energy steadily: once exited 0 with the total up 73 %."""
    scene = load_scene(SCENES / "free_compressed.toml", ["time.dt=0.004", "time.duration=10"])
    result = _run(scene, tmp_path)
    assert result.failure is not None
    text = str(result.failure)
    assert "energy growth" in text and "drifted" in text and "time.dt" in text


@pytest.mark.parametrize("method", ["symplectic_euler", "verlet", "rk4"])
def test_step_above_the_limit_fails_within_the_first_period(cpu, tmp_path, method):
    """dt = 1.1 × the predicted critical step: exit 3 before one period of the lowest mode,
    named as an unstable step."""
    base = load_scene(SCENES / "cantilever_traction.toml", [f"integrator.method={method}"])
    dt = 1.1 * critical_dt(scene_omega_max(base), method)
    scene = load_scene(SCENES / "cantilever_traction.toml", [
        f"integrator.method={method}", f"time.dt={dt!r}", "time.duration=2.0"])
    result = _run(scene, tmp_path)
    assert result.failure is not None and result.failure.time < 0.9  # period ≈ 0.9 s
    assert "unstable" in str(result.failure)


def test_unconverged_implicit_steps_are_a_failure(cpu, tmp_path):
    scene = load_scene(SCENES / "cantilever_traction.toml", [
        "integrator.method=implicit_euler", "integrator.max_newton=1",
        "integrator.max_linear=1", "time.dt=5e-3", "time.duration=0.1"])
    result = _run(scene, tmp_path)
    assert result.failure is not None and "did not converge" in str(result.failure)
    assert "max_newton" in str(result.failure)


def test_stable_neo_hookean_still_inverted_at_the_end_is_a_failure(cpu, tmp_path, capsys):
    """The stable Neo-Hookean survives crush's inversion but ends folded through the wall."""
    code = main(["run", "crush", "--set", "material.model=neo_hookean", "--no-usd",
                 "--no-plot", "--quiet", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 3 and "still inverted at the end" in err
    assert "warning:" in err and "inverted" in err.split("warning:")[1]


def test_until_static_in_float32_does_not_stop_before_the_load_acts(cpu, tmp_path):
    """The round-off floor of the residual once exceeded a 1 kPa traction: rest after 0 steps
    with zero displacement."""
    scene = load_scene(SCENES / "cantilever_traction.toml", [
        F32, "traction.0.value=[0.0,-1000.0]", "damping.mass=8.0", "time.until_static=true",
        "time.duration=20.0", "time.output_every=50"])
    result = _run(scene, tmp_path)
    assert result.at_rest and result.steps > 100
    assert result.frames[-1].probe_uy < -0.01


def test_resume_keeps_the_energy_reference(cpu, tmp_path):
    """A run that fails at a step fails at the same step when resumed from a checkpoint
    before it (the check's memory is part of the checkpoint)."""
    overrides = ["time.dt=0.004", "time.duration=10", "time.output_every=20"]
    scene = load_scene(SCENES / "free_compressed.toml", overrides)
    whole = _run(scene, tmp_path)
    assert whole.failure is not None
    calls = {"n": 0}

    def stop():
        calls["n"] += 1
        return calls["n"] > 40

    out = tmp_path / "part"
    part = run_scene(scene, "cpu", out, outputs=OutputOptions(usd=False, plot=False),
                     control=RunControl(checkpoint_every=20, should_stop=stop))
    assert part.interrupted
    from warp_fvm import resume_run

    resumed = resume_run(out, "cpu")
    assert resumed.failure is not None and resumed.failure.step == whole.failure.step


def test_translation_invariance_in_mixed_and_float64_and_the_float32_loss(cpu):
    """The same scene moved by (1000 m, −500 m): mixed and float64 give the same probe history
    (within 1e-6 of its amplitude); float32 loses it (coordinates of 1000 m have a 6e-5 m ulp:
    the documented failure mode of float32)."""
    def history(precision, shift):
        data = {"name": "beam", "precision": precision,
                "mesh": {"shape": "rectangle", "length": 3.0, "height": 1.5,
                         "origin": [shift[0], shift[1] - 0.75], "cells": [14, 4]},
                "material": {"young": 1e5, "poisson": 0.3, "density": 100.0},
                "time": {"dt": 1e-3, "duration": 0.3},
                "traction": [{"side": "right", "value": [0.0, -800.0]}],
                "fixed": [{"side": "left"}]}
        sim = Simulation(resolve(parse_scene(data)), "cpu")
        out = []
        for _ in range(30):
            sim.step(10)
            out.append(sim.diagnostics().probe_uy)
        return np.array(out)

    for precision in ("mixed", "float64"):
        near, far = history(precision, (0.0, 0.0)), history(precision, (1000.0, -500.0))
        assert np.abs(far - near).max() < 1e-6 * np.abs(near).max(), precision
    near, far = history("float32", (0.0, 0.0)), history("float32", (1000.0, -500.0))
    assert np.abs(far - near).max() > 1e-4 * np.abs(near).max()  # float32: the loss is real


def test_until_static_without_damping_chooses_it(cpu, tmp_path, capsys):
    """No [damping]: c = 2 ω_1 from a Rayleigh estimate of the lowest frequency; the static
    answer equals the one with a hand-tuned damping, for both strain schemes."""
    from warp_fvm.io.scene_build import fundamental_omega

    for scheme in ("triangle", "edge"):
        base = ["time.until_static=true", "time.duration=20", 'precision="float64"',
                f"scheme.strain={scheme}"]
        auto = _run(load_scene(SCENES / "cantilever_traction.toml", base), tmp_path)
        tuned = _run(load_scene(SCENES / "cantilever_traction.toml", base +
                                ["damping.mass=12.0"]), tmp_path)
        assert auto.at_rest and tuned.at_rest
        assert auto.frames[-1].probe_uy == pytest.approx(tuned.frames[-1].probe_uy, rel=1e-4)
    # The estimate: the lowest frequency of the 14 x 4 beam, Rayleigh's upper bound.
    omega = fundamental_omega(load_scene(SCENES / "cantilever_traction.toml"))
    assert 4.0 < omega < 6.0
    code = main(["run", "cantilever_traction", "--set", "time.until_static=true", "--no-usd",
                 "--no-plot", "--out", str(tmp_path / "o")])
    assert code == 0 and "c = 2 ω_1" in capsys.readouterr().err


def test_until_static_free_body_without_damping_is_refused(tmp_path, capsys):
    code = main(["run", "free_compressed", "--set", "time.until_static=true", "--out",
                 str(tmp_path / "o")])
    assert code == 2 and "time.until_static" in capsys.readouterr().err
