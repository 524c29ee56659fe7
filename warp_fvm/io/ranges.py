"""Magnitudes the chosen precision can carry: a scene whose numbers would overflow or underflow
in the run's arithmetic is an input error (exit 2), not a failed simulation (exit 3).

With ``tiny`` and ``max`` the smallest normal and the largest finite number of a floating-point
type, each factor that the kernels multiply must lie in the window
[√tiny · 10³, √max / 10³] (float32: [1.1e-16, 1.8e16]; float64: [1.5e-151, 1.3e151]), so that
a product of two of them stays a normal number six decades away from the limits; the products
of three or more that a run forms are checked against max / 10⁶ themselves. Per precision
(``core/precision.py``) the element work (F, P, the nodal forces and energies) uses its
``compute`` type and the state (positions, velocities, masses) its ``state`` type:

* Lamé constants μ and |λ| (and so P = F S, S = λ tr(E) I + 2 μ E) in the compute window;
* edge lengths h and triangle areas A (D0⁻¹ ~ 1/h in F = D D0⁻¹) in the compute window (A
  against its square); coordinates |x| of the rest and initial shape in the state window, and,
  rounded to the state type, every triangle keeps its orientation and its area within 50 %;
* density ρ and the vertex masses M_i = ρ A_i (and 1/M_i) in the compute window;
* gravity |g|, traction |t|, initial velocity |v| and stretch at most the window's top (and the
  stretch at least its bottom);
* products: the gravity force M |g|, the traction force and work |t| Σh |x|, the elastic force scale
  (|λ| + 2μ) h and the energy scales (|λ| + 2μ) ΣA, ΣM |g| |x|, ½ ΣM |v|² at most max / 10⁶ of
  the compute type; the squared frequency ω² ≈ (|λ| + 2μ) / (ρ h_min²) of the stability estimate
  (float64 numpy) at most the float64 window's top.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.mesh import signed_areas
from ..core.precision import get_precision
from ..errors import _NO_VALUE, SceneError

MARGIN = 1e3


def window(dtype) -> tuple[float, float]:
    """[√tiny · 10³, √max / 10³] of a numpy floating-point type."""
    fi = np.finfo(dtype)
    return math.sqrt(float(fi.tiny)) * MARGIN, math.sqrt(float(fi.max)) / MARGIN


def product_limit(dtype) -> float:
    return float(np.finfo(dtype).max) / MARGIN**2


def _g(x: float) -> str:
    return f"{x:.3g}"


def check_ranges(scene) -> None:
    """``SceneError`` naming the key when a magnitude of ``scene`` does not fit its precision
    (the rules in the module docstring)."""
    p = get_precision(scene.precision)
    c, s = p.compute_np, p.state_np
    lo, hi = window(c)
    slo, shi = window(s)
    big = product_limit(c)
    where = f'precision = "{scene.precision}"'
    wider = "" if scene.precision == "float64" else '; "float64" holds more'

    def fail(key, value, text):
        raise SceneError(f"{text} ({where}{wider})", scene.source, key,
                         _NO_VALUE if value is None else value)

    def inside(x, a, b):
        return a <= x <= b

    mat = scene.material
    lam, mu = mat.lame()
    if not inside(mu, lo, hi) or abs(lam) > hi:
        key = "material.poisson" if inside(mu, lo, hi) else "material.young"
        fail(key, mat.poisson if key == "material.poisson" else mat.young,
             f"gives Lamé constants λ = {_g(lam)}, μ = {_g(mu)} Pa; they must lie within "
             f"[{_g(lo)}, {_g(hi)}] Pa so that F, P and the forces stay finite")
    if not inside(mat.density, lo, hi):
        fail("material.density", mat.density,
             f"must lie within [{_g(lo)}, {_g(hi)}] kg/m³")

    mesh = scene.mesh
    X, T = mesh.vertices, mesh.triangles
    o = np.asarray(scene.origin, dtype=np.float64)
    x0 = o + np.asarray(scene.stretch) * (X - o)
    reach = float(max(np.abs(X).max(), np.abs(x0).max()))
    if reach > shi:
        fail("mesh", None, f"coordinates reach {_g(reach)} m; they must stay within "
             f"±{_g(shi)} m")
    area = signed_areas(X, T)
    edges = np.concatenate([X[T[:, 1]] - X[T[:, 0]], X[T[:, 2]] - X[T[:, 1]],
                            X[T[:, 0]] - X[T[:, 2]]])
    h = np.hypot(edges[:, 0], edges[:, 1])
    h_min, h_max, a_min = float(h.min()), float(h.max()), float(area.min())
    if not (inside(h_min, lo, hi) and inside(h_max, lo, hi) and a_min >= lo * lo):
        fail("mesh", None, f"edges of {_g(h_min)} to {_g(h_max)} m (smallest triangle "
             f"{_g(a_min)} m²): edge lengths must lie within [{_g(lo)}, {_g(hi)}] m")
    stretch = np.asarray(scene.stretch)
    if not (inside(float(stretch.min()), slo, shi) and float(stretch.max()) <= shi):
        fail("initial.stretch", list(scene.stretch), f"must lie within [{_g(slo)}, {_g(shi)}]")
    if s != np.float64:  # the positions are stored in the state type
        for shape in (X, x0):
            exact = signed_areas(shape, T)
            rounded = signed_areas(shape.astype(s).astype(np.float64), T)
            bad = np.flatnonzero(~(np.abs(rounded - exact) <= 0.5 * exact))
            if bad.size:
                fail("mesh", None, f"triangle {bad[0]} (area {_g(exact[bad[0]])} m²) does not "
                     f"survive rounding its coordinates (up to {_g(reach)} m) to "
                     f"{np.dtype(s).name}: move the body nearer the origin")

    dual = np.bincount(T.ravel(), np.repeat(area / 3.0, 3), mesh.vertex_count)
    mass = mat.density * dual
    m_min, m_max, m_sum = float(mass.min()), float(mass.max()), float(mass.sum())
    if not (inside(m_min, lo, hi) and inside(m_max, lo, hi)):
        fail("material.density", mat.density,
             f"gives vertex masses ρ A_i of {_g(m_min)} to {_g(m_max)} kg; they must lie "
             f"within [{_g(lo)}, {_g(hi)}] kg")

    stiff = abs(lam) + 2.0 * mu
    if stiff * h_max > big or stiff * float(area.sum()) > big:
        fail("material.young", mat.young, f"with this mesh gives elastic forces and energies "
             f"beyond {_g(big)}")
    omega2 = stiff / (mat.density * h_min * h_min)
    if omega2 > window(np.float64)[1]:
        fail("material.young", mat.young, f"with density {_g(mat.density)} kg/m³ and edges "
             f"of {_g(h_min)} m gives ω² ≈ {_g(omega2)} 1/s², too large for the stability "
             f"estimate")
    size = max(reach, float(np.ptp(X, axis=0).max()))
    if scene.gravity is not None:
        g = float(np.hypot(*scene.gravity))
        if g > hi or g * m_max > big or g * m_sum * size > big:
            fail("gravity.acceleration", list(scene.gravity),
                 f"must be at most {_g(min(hi, big / max(m_sum * size, m_max, 1e-300)))} m/s² "
                 f"for these masses")
    perimeter = float(h.sum())  # more than the length of any side
    for i, tr in enumerate(scene.tractions):
        t = float(np.hypot(*tr.value))
        if t > hi or t * perimeter * max(size, 1.0) > big:
            fail(f"traction.{i}.value", list(tr.value),
                 f"must be at most {_g(min(hi, big / (perimeter * max(size, 1.0))))} Pa")
    v = float(np.hypot(*scene.velocity))
    if v > shi or 0.5 * m_sum * v * v > big:
        fail("initial.velocity", list(scene.velocity), "gives a kinetic energy beyond "
             f"{_g(big)} J")
