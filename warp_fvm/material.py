"""Hyperelastic material laws as Warp functions (seed §1, §3.2).

Saint Venant–Kirchhoff (``stvk``), with F the deformation gradient:

    E = ½ (Fᵀ F − I)                  Green–Lagrange strain
    S = λ tr(E) I + 2 μ E             second Piola–Kirchhoff stress
    P = F S                           first Piola–Kirchhoff stress, P = ∂Ψ/∂F
    Ψ = ½ λ tr(E)² + μ tr(E²)         strain energy density [J/m²] (unit thickness)

Lamé parameters from Young's modulus E_Y and Poisson's ratio ν, plane strain:

    λ = E_Y ν / ((1 + ν)(1 − 2ν)),    μ = E_Y / (2 (1 + ν));

plane stress replaces λ by λ* = 2 λ μ / (λ + 2 μ).

``material_funcs(scalar, model)`` builds the functions for one precision and one model, so a
kernel compiles exactly the law that the scene uses.
"""


import functools
from types import SimpleNamespace

import warp as wp

MODELS = ("stvk",)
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
    """Warp functions ``pk1(F, lam, mu) -> P`` and ``energy(F, lam, mu) -> Ψ`` for ``model``."""
    if model not in MODELS:
        raise ValueError(f"material model must be one of {MODELS}, got {model!r}")
    mat22 = wp.types.matrix((2, 2), scalar)
    half = scalar(0.5)

    @wp.func
    def green_strain(F: mat22):
        """E = ½ (Fᵀ F − I)."""
        return half * (wp.transpose(F) @ F - wp.identity(n=2, dtype=scalar))

    @wp.func
    def stvk_pk2(E: mat22, lam: scalar, mu: scalar):
        """S = λ tr(E) I + 2 μ E."""
        return lam * wp.trace(E) * wp.identity(n=2, dtype=scalar) + scalar(2.0) * mu * E

    @wp.func
    def stvk_pk1(F: mat22, lam: scalar, mu: scalar):
        """P = F S(E(F))."""
        return F @ stvk_pk2(green_strain(F), lam, mu)

    @wp.func
    def stvk_energy(F: mat22, lam: scalar, mu: scalar):
        """Ψ = ½ λ tr(E)² + μ tr(E²), with tr(E²) = E : E for symmetric E."""
        E = green_strain(F)
        tr = wp.trace(E)
        return half * lam * tr * tr + mu * wp.ddot(E, E)

    return SimpleNamespace(green_strain=green_strain, pk2=stvk_pk2, pk1=stvk_pk1,
                           energy=stvk_energy)
