"""Turek & Hron's CSM3 (issue 16): the mesh clamped to the cylinder's arc, its gmsh file, the
estimator, and a quick run of both strain schemes on the coarse 70 × 4 mesh.

The full study (docs/validation.md, section 6) is ``benchmarks/validation/csm3.py``.
"""

import sys

import numpy as np
import pytest

from conftest import ROOT, SCENES
from warp_fvm import load_scene, parse_scene

sys.path.insert(0, str(ROOT / "benchmarks" / "validation"))
sys.path.insert(0, str(ROOT / "warp_fvm" / "scenes" / "meshes"))
import csm3_problem  # noqa: E402
import make_csm3  # noqa: E402


def test_mesh_follows_the_arc_and_names_its_sides(tmp_path):
    """The left column lies on the cylinder, A is a vertex, each side has its edges, and the
    gmsh file read through ``[mesh] path`` gives back the same mesh and sides."""
    nx, ny = 14, 4
    mesh = make_csm3.csm3_mesh(nx, ny)
    arc = mesh.side_vertices("arc")
    r = np.linalg.norm(mesh.vertices[arc] - np.array(make_csm3.CENTRE), axis=1)
    assert len(arc) == ny + 1 and np.allclose(r, make_csm3.RADIUS, rtol=0, atol=1e-15)
    assert {k: len(v) for k, v in mesh.sides.items() if k != "boundary"} == \
        {"arc": ny, "tip": ny, "bottom": nx, "top": nx}
    tip = mesh.vertices[mesh.side_vertices("tip")]
    assert np.allclose(tip[:, 0], 0.6) and np.min(np.linalg.norm(tip - (0.6, 0.2), axis=1)) < 1e-15
    # Area: ∫ (0.6 − arc_x(y)) dy = 0.4 × 0.02 − ∫ √(r² − s²) ds over |s| ≤ 0.01; the chords of
    # the arc leave ny thin segments of the cylinder inside the mesh (so a little more).
    r0, h = 0.05, 0.01
    exact = 0.4 * 0.02 - (h * np.sqrt(r0**2 - h**2) + r0**2 * np.arcsin(h / r0))
    a = mesh.vertices[mesh.triangles]
    d1, d2 = a[:, 1] - a[:, 0], a[:, 2] - a[:, 0]
    area = 0.5 * np.sum(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    assert area == pytest.approx(exact, rel=2e-4) and area > exact
    path = make_csm3.write_msh(tmp_path / "m.msh", nx, ny)
    scene = parse_scene({"mesh": {"path": str(path)},
                         "material": {"young": 1.4e6, "poisson": 0.4, "density": 1e3},
                         "time": {"dt": 1e-5, "duration": 1e-4},
                         "fixed": [{"side": "arc"}]})
    np.testing.assert_array_equal(scene.mesh.vertices, mesh.vertices)
    for side in ("arc", "tip", "bottom", "top"):
        np.testing.assert_array_equal(scene.mesh.side_vertices(side), mesh.side_vertices(side))
    with pytest.raises(ValueError, match="even"):
        make_csm3.csm3_mesh(10, 3)


def test_shipped_scene_is_the_benchmark():
    """scenes/csm3.toml: its mesh file's arc clamped, the paper's material and load, probe A."""
    scene = load_scene(SCENES / "csm3.toml")
    assert scene.scheme == "edge" and scene.mesh.triangle_count == 2 * 140 * 8
    m = scene.material
    assert m.young == pytest.approx(csm3_problem.YOUNG) and m.poisson == 0.4
    assert m.density == 1000.0 and scene.gravity == (0.0, -2.0)
    assert list(scene.fixed) == ["arc"]
    assert scene.probe == make_csm3.TIP_POINT


def test_estimator_recovers_a_known_swing():
    """A swing with a higher harmonic and a small fast mode: the estimator returns the frequency
    and the extremes' mean and half-range over one or three whole periods."""
    f, mean, amp = 1.1, -0.064, 0.065
    t = np.arange(0.0, 3.5, csm3_problem.SAMPLE)
    w = 2 * np.pi * f * t
    uy = mean + amp * np.cos(w) + 0.002 * (np.cos(2 * w) - 1)  # extremes stay at t = k/f, k/f + 1/2f
    ux = -0.014 * (1 - np.cos(w))
    for periods in (1, 3):
        e = csm3_problem.estimate(t, ux, uy, periods)
        assert e["frequency"] == pytest.approx(f, rel=1e-6)
        assert e["uy_amplitude"] == pytest.approx(amp, rel=1e-6)
        assert e["uy_mean"] == pytest.approx(mean, abs=1e-9)
        assert e["ux_mean"] == pytest.approx(-0.014, rel=1e-6)
        assert e["ux_amplitude"] == pytest.approx(0.014, rel=1e-6)
    assert np.isnan(csm3_problem.estimate(t[:500], ux[:500], uy[:500])["frequency"])


def test_coarse_csm3_edge_scheme_near_the_paper_triangles_locked(cpu):
    """70 × 4 cells (four through the 0.02 m thickness), one whole period from release: the edge
    scheme is within 3 % of the paper's amplitude and 1 % of its frequency (−2.4 %, +0.5 %);
    linear triangles lock (−24 %, +14 %) and are several times further off."""
    edge = csm3_problem.run(csm3_problem.Config(70, 4, "edge"), cpu)
    tri = csm3_problem.run(csm3_problem.Config(70, 4, "triangle"), cpu)
    assert not edge["failure"] and not tri["failure"]
    assert abs(edge["uy_amplitude_error"]) < 0.03 and abs(edge["frequency_error"]) < 0.01
    assert abs(tri["uy_amplitude_error"]) > 0.15 and tri["frequency_error"] > 0.08
    assert abs(tri["uy_amplitude_error"]) > 5 * abs(edge["uy_amplitude_error"])
    # The swing starts at the top: u_y returns to about 0 (within 0.1 mm) and u_x is lowest
    # when u_y is.
    assert abs(edge["uy_max"]) < 1e-4 and edge["ux_mean"] < 0


def test_a_blow_up_after_the_last_periodic_check_is_a_failure_not_an_estimate(cpu, monkeypatch):
    """A run whose state overflows between two failure checks (here: no periodic check at all,
    symplectic Euler at 2.5 × its critical step) is recorded as failed with NaN estimates,
    never as a frequency read off non-finite samples."""
    monkeypatch.setattr(csm3_problem, "CHECK_EVERY", 1e9)
    r = csm3_problem.run(csm3_problem.Config(10, 2, "edge", factor=2.5), cpu, duration=0.2)
    assert r["failure"]
    assert all(np.isnan(r[k]) for k in ("frequency", "uy_amplitude", "frequency_error", "error"))


def test_a_run_too_short_for_a_whole_period_is_a_failure_not_a_half_estimate(cpu):
    """0.3 s from release holds no whole period of the swing (about 0.9 s): the run is recorded as
    failed with every estimate NaN, not with a frequency and a NaN amplitude."""
    r = csm3_problem.sample_tip(csm3_problem.Simulation(csm3_problem.parse_scene(
        csm3_problem.scene_dict(csm3_problem.Config(10, 2), 5e-5, 0.3)), cpu), 20, 0.3, None)
    assert r["failure"] == "no whole period of u_y in the samples"
    assert all(np.isnan(r[k]) for k in ("frequency", "uy_amplitude", "uy_mean", "error"))
