"""An independent CSM3 reference: quadratic (P2) triangles, total Lagrangian StVK, the
energy-conserving Newmark average-acceleration rule, consistent mass (scikit-fem + SciPy).

Nothing is shared with warp_fvm but the physics (Turek & Hron 2006, CSM3): the beam from the
cylinder's arc (centre (0.2, 0.2), radius 0.05, clamped) to x = 0.6, 0.19 ≤ y ≤ 0.21; plane
strain StVK with λ = 2e6 Pa, μ = 0.5e6 Pa; ρ = 1000 kg/m³; gravity 2 m/s² downward; released
from rest undeformed. The mesh is made here: nx × ny mapped cells, row j at
y_j = 0.19 + 0.02 j/ny spaced evenly in x from the arc, x = 0.2 + √(0.05² − (y − 0.2)²), to 0.6,
each cell cut along the diagonal from its lower left to its upper right corner; the clamped
boundary is the left column's chords (at most 1.6e-5 m from the arc at ny = 8); A = (0.6, 0.2)
is a vertex (ny even).

Weak form (u the displacement, F = I + ∇u, E = ½(FᵀF − I), S = λ tr E I + 2μ E, P = F S):

    ∫ ρ ü · v + ∫ P(∇u) : ∇v = ∫ ρ g · v      for all v vanishing on the arc,

with the tangent dP[δu] = ∇δu S + F (λ tr δE I + 2μ δE), δE = ½(∇δuᵀ F + Fᵀ ∇δu), assembled
exactly per Newton iteration (scikit-fem's quadrature, order 4 for P2). Newmark with β = ¼,
γ = ½ (the trapezoidal rule: second order, no numerical damping, energy-conserving for
linear problems):

    a_{n+1} = 4/Δt² (u_{n+1} − u_n − Δt v_n) − a_n,   v_{n+1} = v_n + Δt/2 (a_n + a_{n+1}),

solved for u_{n+1} from the predictor u_n + Δt v_n + ½Δt² a_n by modified Newton on
R = M a_{n+1} + f_int(u_{n+1}) − f_ext: the Jacobian 4/Δt² M + K_T at the predictor, factored
once per step (sparse LU), iterated to max |Δu| ≤ 1e-10 m. a_0 = M⁻¹(f_ext − f_int(0)).

    python benchmarks/validation/reference/csm3_p2_newmark.py --cells 70 4 --dt 1e-3 \\
        --duration 1.45 [--out FILE.csv]

prints the wall time and writes the tip displacement every step (t, u_x(A), u_y(A) [s, m]).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # validation/, for peaks.py
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # benchmarks/, for harness.py
import harness  # noqa: E402
import peaks  # noqa: E402

CENTRE, RADIUS, TIP_X, Y_LOW, THICKNESS = (0.2, 0.2), 0.05, 0.6, 0.19, 0.02  # m
LAM, MU, RHO, GRAVITY = 2.0e6, 0.5e6, 1000.0, (0.0, -2.0)  # Pa, Pa, kg/m³, m/s²
NEWTON_TOL = 1e-10  # m, max |Δu| of the last Newton update
MAX_NEWTON = 20


def beam_mesh(nx: int, ny: int, clamp: str = "arc"):
    """The mapped nx × ny mesh of the beam (module docstring) as a scikit-fem ``MeshTri``;
    ``clamp = "straight"``: the left end is instead the vertical line through the arc's ends,
    x = 0.2 + √(0.05² − 0.01²) (the beam 0.6 − 0.24899 = 0.35101 m long)."""
    from skfem import MeshTri

    if ny % 2:
        raise ValueError("ny must be even (A = (0.6, 0.2) a vertex)")
    y = Y_LOW + THICKNESS * np.arange(ny + 1) / ny
    x0 = CENTRE[0] + np.sqrt(RADIUS**2 - (y - CENTRE[1]) ** 2)
    if clamp == "straight":
        x0 = np.full_like(x0, x0[0])
    elif clamp != "arc":
        raise ValueError(f"clamp must be 'arc' or 'straight', got {clamp!r}")
    s = np.arange(nx + 1) / nx
    X = x0[None, :] + (TIP_X - x0[None, :]) * s[:, None]  # [nx + 1, ny + 1]
    Y = np.broadcast_to(y[None, :], X.shape)
    points = np.stack([X.ravel(), Y.ravel()])  # vertex (i, j) = i (ny + 1) + j
    idx = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()  # lower left, lower right
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()  # upper right, upper left
    tris = np.concatenate([np.stack([a, b, c]), np.stack([a, c, d])], axis=1)
    return MeshTri(points, tris)


def forms():
    """The scikit-fem forms: internal force, tangent, mass, gravity load."""
    from skfem import BilinearForm, LinearForm
    from skfem.helpers import ddot, dot, eye, grad, mul, trace, transpose

    def stress(w):
        H = grad(w["u"])  # [2, 2, elements, points]
        I = eye(np.ones(H.shape[2:]), 2)  # noqa: E741
        F = I + H
        E = 0.5 * (mul(transpose(F), F) - I)
        S = LAM * trace(E) * I + 2.0 * MU * E
        return F, S, I

    @LinearForm
    def internal(v, w):
        F, S, _ = stress(w)
        return ddot(mul(F, S), grad(v))

    @BilinearForm
    def tangent(du, v, w):
        F, S, I = stress(w)
        dF = grad(du)
        dE = 0.5 * (mul(transpose(dF), F) + mul(transpose(F), dF))
        dS = LAM * trace(dE) * I + 2.0 * MU * dE
        return ddot(mul(dF, S) + mul(F, dS), grad(v))

    @BilinearForm
    def mass(u, v, w):
        return RHO * dot(u, v)

    @LinearForm
    def weight(v, w):
        return RHO * (GRAVITY[0] * v[0] + GRAVITY[1] * v[1])

    return internal, tangent, mass, weight


def simulate(nx: int, ny: int, dt: float, duration: float, log_every: float = 0.1,
             clamp: str = "arc") -> dict:
    """Run the reference; returns t [s], ux, uy [m] of A at every step, dofs and wall [s]."""
    from scipy.sparse.linalg import splu
    from skfem import Basis, ElementTriP2, ElementVector

    mesh = beam_mesh(nx, ny, clamp)
    left = float(mesh.p[0].min())
    basis = Basis(mesh, ElementVector(ElementTriP2()), intorder=4)
    internal, tangent, mass, weight = forms()
    if clamp == "arc":
        clamped = mesh.facets_satisfying(
            lambda x: np.hypot(x[0] - CENTRE[0], x[1] - CENTRE[1]) <= RADIUS + 1e-12)
    else:
        clamped = mesh.facets_satisfying(lambda x: x[0] <= left + 1e-12)
    fixed = basis.get_dofs(clamped).all()
    free = np.setdiff1d(np.arange(basis.N), fixed)
    tip = int(np.argmin(np.hypot(mesh.p[0] - TIP_X, mesh.p[1] - CENTRE[1])))
    dx, dy = basis.nodal_dofs[:, tip]
    M = mass.assemble(basis).tocsr()
    f_ext = weight.assemble(basis)
    Mff = M[free][:, free].tocsc()

    def f_int(u):
        return internal.assemble(basis, u=basis.interpolate(u))

    u, v = np.zeros(basis.N), np.zeros(basis.N)
    a = np.zeros(basis.N)
    a[free] = splu(Mff).solve((f_ext - f_int(u))[free])
    steps = int(round(duration / dt))
    t_out, ux, uy = [0.0], [0.0], [0.0]
    newton = 0
    start = time.perf_counter()
    c = 4.0 / dt**2
    for n in range(1, steps + 1):
        un = u.copy()
        u = un + dt * v + 0.5 * dt**2 * a  # predictor
        lu = None
        for it in range(MAX_NEWTON):
            acc = c * (u - un - dt * v) - a
            R = M @ acc + f_int(u) - f_ext
            if lu is None:  # the Jacobian of the step's first iterate (modified Newton)
                J = c * M + tangent.assemble(basis, u=basis.interpolate(u))
                lu = splu(J[free][:, free].tocsc())
            du = np.zeros(basis.N)
            du[free] = lu.solve(-R[free])
            u = u + du
            newton += 1
            if np.max(np.abs(du)) <= NEWTON_TOL:
                break
        else:
            raise RuntimeError(f"Newton did not converge at step {n}")
        a_new = c * (u - un - dt * v) - a
        v = v + 0.5 * dt * (a + a_new)
        a = a_new
        t_out.append(n * dt)
        ux.append(u[dx])
        uy.append(u[dy])
        if log_every and (n * dt) % log_every < dt * 0.5:
            print(f"  t = {n * dt:.3f} s, u_y(A) = {1e3 * u[dy]:.4f} mm, "
                  f"{time.perf_counter() - start:.1f} s", flush=True)
    return {"t": np.array(t_out), "ux": np.array(ux), "uy": np.array(uy), "dofs": basis.N,
            "newton": newton, "steps": steps, "wall_s": time.perf_counter() - start}


def write_series(path: Path, result: dict, about: str) -> Path:
    """CSV of t [s], ux, uy [m]: the harness header, ``about`` as a comment, the samples."""
    rows = "".join(f"{t:.6f},{x:.9e},{y:.9e}\n"
                   for t, x, y in zip(result["t"], result["ux"], result["uy"]))
    return harness.write_text(path, f"# {about}\nt,ux,uy\n{rows}")


def main(argv=None) -> None:
    p = harness.parser(__doc__.splitlines()[0], device=False)
    p.add_argument("--cells", type=int, nargs=2, default=(70, 4))
    p.add_argument("--dt", type=float, default=1e-3)
    p.add_argument("--duration", type=float, default=1.45)
    p.add_argument("--clamp", choices=("arc", "straight"), default="arc")
    p.add_argument("--out", type=Path)
    a = p.parse_args(argv)
    r = simulate(*a.cells, a.dt, a.duration, clamp=a.clamp)
    y = peaks.swing(r["t"], r["uy"], periods=1)
    x = peaks.companion(r["t"], r["ux"], y)
    print(f"P2 {a.cells[0]}x{a.cells[1]}, {r['dofs']} dofs, dt {a.dt:g} s: {r['steps']} steps, "
          f"{r['newton']} Newton iterations, {r['wall_s']:.1f} s; first period: f = "
          f"{y.frequency:.6f} Hz, u_y = {1e3 * y.mean:.4f} ± {1e3 * y.amplitude:.4f} mm, "
          f"u_x = {1e3 * x.mean:.4f} ± {1e3 * x.amplitude:.4f} mm")
    if a.out is not None:
        import scipy
        import skfem

        print("wrote " + str(write_series(
            a.out, r, f"CSM3 reference: P2 {a.cells[0]}x{a.cells[1]} ({r['dofs']} dofs), "
            f"{a.clamp} clamp, Newmark average acceleration dt {a.dt:g} s, consistent mass; "
            f"scikit-fem {skfem.__version__}, scipy {scipy.__version__}; wall {r['wall_s']:.0f} "
            "s; made by csm3_p2_newmark.py")))


if __name__ == "__main__":
    main()
