"""Mesh generation, validation and median-dual geometry."""

import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT
from warp_fvm.errors import SceneError
from warp_fvm.core.geometry import dual_geometry
from warp_fvm.core.mesh import build_mesh, rectangle, signed_areas


@pytest.mark.parametrize("diagonal", ["right", "left", "alternate"])
def test_rectangle_topology(diagonal):
    m = rectangle(4.0, 2.0, cells=(5, 3), origin=(0.0, -1.0), diagonal=diagonal)
    assert m.vertex_count == 6 * 4 and m.triangle_count == 2 * 5 * 3
    assert (signed_areas(m.vertices, m.triangles) > 0).all()  # counter-clockwise
    np.testing.assert_allclose(m.vertices[m.side_vertices("left")][:, 0], 0.0)
    np.testing.assert_allclose(m.vertices[m.side_vertices("right")][:, 0], 4.0)
    np.testing.assert_allclose(m.vertices[m.side_vertices("bottom")][:, 1], -1.0)
    np.testing.assert_allclose(m.vertices[m.side_vertices("top")][:, 1], 1.0)
    assert len(m.sides["left"]) == 3 and len(m.sides["top"]) == 5
    assert len(m.sides["boundary"]) == 2 * (5 + 3)


def test_diagonal_directions():
    """right: lower-left to upper-right; left: lower-right to upper-left (one cell)."""
    edges = lambda m: {tuple(sorted(e)) for t in m.triangles for e in ((t[0], t[1]), (t[1], t[2]),
                                                                        (t[2], t[0]))}
    assert (0, 3) in edges(rectangle(1, 1, cells=(1, 1), diagonal="right"))
    assert (1, 2) in edges(rectangle(1, 1, cells=(1, 1), diagonal="left"))
    alt = rectangle(2, 1, cells=(2, 1), diagonal="alternate")
    assert (0, 4) in edges(alt) and (2, 4) in edges(alt)  # cell 0 cut right, cell 1 cut left


@pytest.mark.parametrize("diagonal", ["right", "alternate"])
def test_dual_geometry(diagonal):
    rng = np.random.default_rng(1)
    m = rectangle(3.0, 1.0, cells=(7, 3), diagonal=diagonal)
    X = m.vertices.copy()
    interior = np.setdiff1d(np.arange(m.vertex_count), m.side_vertices("boundary"))
    X[interior] += rng.uniform(-0.05, 0.05, (len(interior), 2))  # irregular interior
    m = build_mesh(X, m.triangles)
    g = dual_geometry(m)
    # Control volumes tile the body.
    assert g.dual_area.sum() == pytest.approx(3.0, rel=1e-13)
    assert (g.dual_area > 0).all()
    # The three corner vectors of a triangle close.
    np.testing.assert_allclose(g.corner.sum(axis=1), 0.0, atol=1e-14)
    # g_i = −A_e ∇N_i: rows of D0⁻¹ are ∇N_j, ∇N_k; ∇N_i = −∇N_j − ∇N_k.
    grad = np.stack([-g.dm_inv.sum(axis=1), g.dm_inv[:, 0], g.dm_inv[:, 1]], axis=1)
    np.testing.assert_allclose(g.corner, -g.triangle_area[:, None, None] * grad, atol=1e-14)


def square():
    return np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]), [[0, 1, 2], [0, 2, 3]]


@pytest.mark.parametrize("vertices, triangles, words", [
    (square()[0], [[0, 1, 2], [0, 3, 2]], "clockwise"),
    (np.array([[0, 0], [1, 0], [2, 0], [0, 1.0]]), [[0, 1, 2], [0, 1, 3]], "zero area"),
    (square()[0], [[0, 1, 5], [0, 2, 3]], "outside"),
    (square()[0], [[0, 1, -1], [0, 2, 3]], "outside"),
    (square()[0], [[0, 1, 1], [0, 2, 3]], "repeats a vertex"),
    (square()[0], [[0, 1, 2], [1, 2, 0], [0, 2, 3]], "more than once"),
    (np.vstack([square()[0], [[5.0, 5.0]]]), square()[1], "not used"),
    (np.array([[0, 0], [1, 0], [1, np.nan], [0, 1.0]]), square()[1], "non-finite"),
    (np.array([[0, 0], [1, 0], [0, 1], [-1, 0], [0, -1.0]]),
     [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 1, 2]], "more than once"),
    (np.array([[0, 0], [1, 0], [0.5, 1], [0.5, -1], [0.5, 2.0]]),
     [[0, 1, 2], [1, 0, 3], [0, 1, 4]], "non-manifold"),
    (square()[0], [[0.5, 1, 2], [0, 2, 3]], "integers"),
    (np.zeros((2, 2)), [[0, 1, 1]], "at least 3"),
])
def test_validation_errors(vertices, triangles, words):
    with pytest.raises(SceneError, match=words) as err:
        build_mesh(vertices, triangles, source="part.toml")
    assert str(err.value).startswith("part.toml: mesh.") and "\n" not in str(err.value)


def test_named_side_from_vertex_set():
    X, T = square()
    m = build_mesh(X, T, {"base": [0, 1], "corner": [0]})
    assert m.sides["base"].tolist() == [[0, 1]]
    assert len(m.sides["corner"]) == 0  # a single vertex carries no edge


def test_make_cook_regenerates_the_shipped_mesh(tmp_path):
    """The generator of scenes/meshes/cook.msh runs (it once imported a module the core
    redesign removed) and writes the shipped file byte for byte."""
    pytest.importorskip("meshio")
    out = tmp_path / "cook.msh"
    proc = subprocess.run([sys.executable, str(ROOT / "scenes" / "meshes" / "make_cook.py"),
                           "--out", str(out)], capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert proc.returncode == 0, proc.stderr
    assert out.read_bytes() == (ROOT / "scenes" / "meshes" / "cook.msh").read_bytes()
