"""Hyperelastic material laws as Warp functions (seed §1, §3.2, §6.1).

Each model gives, for the deformation gradient F and Lamé parameters (λ, μ):
the first Piola–Kirchhoff stress P(F) = ∂Ψ/∂F, the energy density Ψ(F) [J/m²] (unit thickness)
and the directional derivative dP(F; dF) used by the implicit integrators' tangent stiffness.

``stvk`` (Saint Venant–Kirchhoff, the seed's):
    E = ½ (Fᵀ F − I),  S = λ tr(E) I + 2 μ E,  P = F S,  Ψ = ½ λ tr(E)² + μ tr(E²);
    dE = ½ (dFᵀ F + Fᵀ dF),  dP = dF S + F (λ tr(dE) I + 2 μ dE).
``linear`` (small-strain Hooke, for comparison with beam theory):
    ε = ½ (F + Fᵀ) − I,  P = σ = λ tr(ε) I + 2 μ ε,  Ψ = ½ λ tr(ε)² + μ ε:ε;  dP = σ(dε).
``neo_hookean`` (the stable Neo-Hookean of Smith, de Goes & Kim 2018, in 2D, without the log
term): with J = det F, cof F = J F⁻ᵀ (linear in F in 2D), λ' = λ + μ and α = 1 + μ/λ',
    Ψ = ½ μ (tr(FᵀF) − 2) + ½ λ' (J − α)² − ½ μ²/λ',   P = μ F + λ' (J − α) cof F,
    dP = μ dF + λ' (cof F : dF) cof F + λ' (J − α) cof(dF).
It is stress-free at F = I, linearises to the same Hooke law as StVK and ``linear`` (the shift
λ' = λ + μ makes the small-strain λ agree), and stays finite and restoring through J ≤ 0: it has
no log(J) term, so inverted triangles are pushed back instead of crashing the run.

Lamé parameters from Young's modulus E_Y and Poisson's ratio ν, plane strain:

    λ = E_Y ν / ((1 + ν)(1 − 2ν)),    μ = E_Y / (2 (1 + ν));

plane stress replaces λ by λ* = 2 λ μ / (λ + 2 μ).

``material_funcs(scalar, model)`` builds the functions for one precision and one model, so a
kernel compiles exactly the law that the scene uses.
"""


import functools
from types import SimpleNamespace

import warp as wp

MODELS = ("stvk", "linear", "neo_hookean")
PLANES = ("strain", "stress")


def lame(young: float, poisson: float, plane: str = "strain") -> tuple[float, float]:
    """(λ, μ) [Pa] from Young's modulus [Pa] and Poisson's ratio, for plane strain or stress."""
    lam = young * poisson / ((1.0 + poisson) * (1.0 - 2.0 * poisson))
    mu = young / (2.0 * (1.0 + poisson))
    if plane == "stress":
        lam = 2.0 * lam * mu / (lam + 2.0 * mu)
    elif plane != "strain":
        raise ValueError(f"plane must be one of {PLANES}, got {plane!r}")
    return lam, mu


@functools.cache
def material_funcs(scalar, model: str = "stvk") -> SimpleNamespace:
    """Warp functions ``pk1(F, lam, mu)``, ``energy(F, lam, mu)``, ``dpk1(F, dF, lam, mu)``."""
    if model not in MODELS:
        raise ValueError(f"material model must be one of {MODELS}, got {model!r}")
    mat22 = wp.types.matrix((2, 2), scalar)
    half, two = scalar(0.5), scalar(2.0)

    @wp.func
    def eye():
        """I (2 × 2)."""
        return wp.identity(n=2, dtype=scalar)

    @wp.func
    def hooke(e: mat22, lam: scalar, mu: scalar):
        """λ tr(e) I + 2 μ e."""
        return lam * wp.trace(e) * eye() + two * mu * e

    @wp.func
    def hooke_energy(e: mat22, lam: scalar, mu: scalar):
        """½ λ tr(e)² + μ e : e (e symmetric, so e : e = tr(e²))."""
        tr = wp.trace(e)
        return half * lam * tr * tr + mu * wp.ddot(e, e)

    @wp.func
    def green_strain(F: mat22):
        """E = ½ (Fᵀ F − I)."""
        return half * (wp.transpose(F) @ F - eye())

    @wp.func
    def stvk_pk1(F: mat22, lam: scalar, mu: scalar):
        """P = F S(E(F)), S = λ tr(E) I + 2 μ E."""
        return F @ hooke(green_strain(F), lam, mu)

    @wp.func
    def stvk_energy(F: mat22, lam: scalar, mu: scalar):
        """Ψ = ½ λ tr(E)² + μ tr(E²)."""
        return hooke_energy(green_strain(F), lam, mu)

    @wp.func
    def stvk_dpk1(F: mat22, dF: mat22, lam: scalar, mu: scalar):
        """dP = dF S + F (λ tr(dE) I + 2 μ dE), dE = ½ (dFᵀ F + Fᵀ dF)."""
        dE = half * (wp.transpose(dF) @ F + wp.transpose(F) @ dF)
        return dF @ hooke(green_strain(F), lam, mu) + F @ hooke(dE, lam, mu)

    @wp.func
    def small_strain(F: mat22):
        """ε = ½ (F + Fᵀ) − I."""
        return half * (F + wp.transpose(F)) - eye()

    @wp.func
    def linear_pk1(F: mat22, lam: scalar, mu: scalar):
        """P = σ = λ tr(ε) I + 2 μ ε."""
        return hooke(small_strain(F), lam, mu)

    @wp.func
    def linear_energy(F: mat22, lam: scalar, mu: scalar):
        """Ψ = ½ λ tr(ε)² + μ ε : ε."""
        return hooke_energy(small_strain(F), lam, mu)

    @wp.func
    def linear_dpk1(F: mat22, dF: mat22, lam: scalar, mu: scalar):
        """dP = λ tr(dε) I + 2 μ dε, dε = ½ (dF + dFᵀ)."""
        return hooke(half * (dF + wp.transpose(dF)), lam, mu)

    @wp.func
    def cofactor(F: mat22):
        """cof F = J F⁻ᵀ = [[F11, −F10], [−F01, F00]]."""
        return mat22(F[1, 1], -F[1, 0], -F[0, 1], F[0, 0])

    @wp.func
    def nh_pk1(F: mat22, lam: scalar, mu: scalar):
        """P = μ F + λ' (J − α) cof F, λ' = λ + μ, α = 1 + μ/λ'."""
        lp = lam + mu
        return mu * F + lp * (wp.determinant(F) - (scalar(1.0) + mu / lp)) * cofactor(F)

    @wp.func
    def nh_energy(F: mat22, lam: scalar, mu: scalar):
        """Ψ = ½ μ (tr(FᵀF) − 2) + ½ λ' (J − α)² − ½ μ²/λ'."""
        lp = lam + mu
        d = wp.determinant(F) - (scalar(1.0) + mu / lp)
        return half * mu * (wp.ddot(F, F) - two) + half * lp * d * d - half * mu * mu / lp

    @wp.func
    def nh_dpk1(F: mat22, dF: mat22, lam: scalar, mu: scalar):
        """dP = μ dF + λ' (cof F : dF) cof F + λ' (J − α) cof(dF)."""
        lp = lam + mu
        C = cofactor(F)
        d = wp.determinant(F) - (scalar(1.0) + mu / lp)
        return mu * dF + lp * wp.ddot(C, dF) * C + lp * d * cofactor(dF)

    laws = {"stvk": (stvk_pk1, stvk_energy, stvk_dpk1),
            "linear": (linear_pk1, linear_energy, linear_dpk1),
            "neo_hookean": (nh_pk1, nh_energy, nh_dpk1)}
    pk1, energy, dpk1 = laws[model]
    return SimpleNamespace(green_strain=green_strain, pk1=pk1, energy=energy, dpk1=dpk1)
