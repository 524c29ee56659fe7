"""3D tetrahedral vertex-centred FV: geometry, forces, physics contracts (CPU, fast)."""

import itertools

import numpy as np
import pytest
import warp as wp

from warp_fvm.core.builder import ModelBuilder
from warp_fvm.core.builder3d import TetModelBuilder
from warp_fvm.core.geometry3d import dual_geometry3, opposite_face_vectors
from warp_fvm.core.materials import Linear, NeoHookean, StVK
from warp_fvm.core.tetmesh import BOX_SIDES, box, build_tet_mesh, tet_volumes
from warp_fvm.solvers import SymplecticEuler, Verlet

MAT = dict(young=1.0e6, poisson=0.3, density=1000.0)


def _jitter(mesh, scale, seed=0):
    """Interior vertices moved randomly by up to ``scale`` × the cell size (rest shape stays a
    valid box mesh with the same boundary)."""
    X = mesh.vertices.copy()
    lo, hi = X.min(axis=0), X.max(axis=0)
    interior = np.all((X > lo + 1e-12) & (X < hi - 1e-12), axis=1)
    rng = np.random.default_rng(seed)
    h = (hi - lo).min() / 4
    X[interior] += scale * h * rng.uniform(-1, 1, (interior.sum(), 3))
    return build_tet_mesh(X, mesh.tets, {k: v for k, v in mesh.sides.items() if k != "boundary"})


@pytest.fixture(scope="module")
def mesh():
    return _jitter(box(1.0, 0.5, 0.75, cells=(3, 2, 2), origin=(0.2, -0.1, 0.3)), 0.3)


def test_box_is_a_positive_conforming_closed_mesh(mesh):
    V = tet_volumes(mesh.vertices, mesh.tets)
    assert (V > 0).all() and np.isclose(V.sum(), 1.0 * 0.5 * 0.75)
    assert mesh.tet_count == 6 * 12
    # Closed surface: outward face area vectors sum to zero; x-moment gives the volume.
    f = mesh.boundary_faces
    X = mesh.vertices
    n = 0.5 * np.cross(X[f[:, 1]] - X[f[:, 0]], X[f[:, 2]] - X[f[:, 0]])
    assert np.allclose(n.sum(axis=0), 0.0, atol=1e-12)
    centroid = X[f].mean(axis=1)
    assert np.isclose(np.sum(centroid[:, 0] * n[:, 0]), V.sum())
    # The six sides partition the boundary, each with its outward normal.
    normals = {"left": (-1, 0, 0), "right": (1, 0, 0), "bottom": (0, -1, 0), "top": (0, 1, 0),
               "back": (0, 0, -1), "front": (0, 0, 1)}
    assert sum(len(mesh.sides[s]) for s in BOX_SIDES) == len(f)
    for side in BOX_SIDES:
        s = mesh.sides[side]
        ns = 0.5 * np.cross(X[s[:, 1]] - X[s[:, 0]], X[s[:, 2]] - X[s[:, 0]])
        unit = ns / np.linalg.norm(ns, axis=1, keepdims=True)
        assert np.allclose(unit, normals[side])


@pytest.mark.parametrize("pattern", ["mirrored", "kuhn"])
def test_box_patterns_are_conforming(pattern):
    """A non-conforming split would leave interior faces unmatched: the boundary would have
    more than the 2 × 2 (nx ny + ny nz + nz nx) faces of the box's surface."""
    n = (3, 4, 2)
    mesh = box(1.0, 1.0, 1.0, cells=n, pattern=pattern)
    assert len(mesh.boundary_faces) == 4 * (n[0] * n[1] + n[1] * n[2] + n[2] * n[0])
    assert (tet_volumes(mesh.vertices, mesh.tets) > 0).all()


def test_mirrored_box_is_symmetric():
    """Mirrored cells with even counts: the mesh maps onto itself under z → −z (so a beam
    bent in y does not move in z)."""
    mesh = box(2.0, 0.4, 0.4, cells=(4, 2, 2), origin=(0.0, -0.2, -0.2))
    X = mesh.vertices
    mirror = X * np.array([1.0, 1.0, -1.0])
    index = {tuple(np.round(p, 12)): i for i, p in enumerate(X)}
    image = np.array([index[tuple(np.round(p, 12))] for p in mirror])
    key = lambda tets: {tuple(sorted(t)) for t in tets.tolist()}  # noqa: E731
    assert key(image[mesh.tets]) == key(mesh.tets)


def test_dual_volumes_and_corner_vectors(mesh):
    g = dual_geometry3(mesh)
    assert np.isclose(g.dual_volume.sum(), g.tet_volume.sum())
    assert np.allclose(g.corner.sum(axis=1), 0.0, atol=1e-14)  # Σ_q g_q = 0 per tet
    # g_q = ⅓ n A of the face opposite q (the closed sub-cell), = −V ∇N_q.
    assert np.allclose(g.corner, opposite_face_vectors(mesh) / 3.0, atol=1e-14)
    # Σ_q g_q ⊗ X_q = −V I (a linear field's gradient is reproduced exactly).
    XT = mesh.vertices[mesh.tets]
    M = np.einsum("eqa,eqb->eab", g.corner, XT)
    assert np.allclose(M, -g.tet_volume[:, None, None] * np.eye(3), atol=1e-13)


def _dual_face_vector(Xt, q):
    """Area vector of the median-dual faces of corner q in one tet, built from the quads
    (m_qr, c_face1, c_tet, c_face2) and oriented out of q's sub-cell."""
    c_tet = Xt.mean(axis=0)
    total = np.zeros(3)
    for r in range(4):
        if r == q:
            continue
        s, t = [p for p in range(4) if p not in (q, r)]
        m = 0.5 * (Xt[q] + Xt[r])
        c1, c2 = Xt[[q, r, s]].mean(axis=0), Xt[[q, r, t]].mean(axis=0)
        a = 0.5 * np.cross(c_tet - m, c2 - c1)  # quad m → c1 → c_tet → c2
        total += a if a @ (Xt[r] - Xt[q]) > 0 else -a
    return total


def test_corner_vectors_are_the_median_dual_faces(mesh):
    g = dual_geometry3(mesh)
    for e in range(0, mesh.tet_count, 7):
        Xt = mesh.vertices[mesh.tets[e]]
        for q in range(4):
            assert np.allclose(_dual_face_vector(Xt, q), g.corner[e, q], atol=1e-14)


def _fem_forces(mesh, x, law):
    """P1 FEM nodal forces −Σ_e V_e P(F_e) ∇N_q from the barycentric gradients of the 4 × 4
    system [1 X] (independent of D0⁻¹ and of the corner vectors)."""
    f = np.zeros_like(x)
    for tet in mesh.tets:
        Xt, xt = mesh.vertices[tet], x[tet]
        A = np.hstack([np.ones((4, 1)), Xt])
        grad = np.linalg.inv(A)[1:].T  # row q: ∇N_q
        V = abs(np.linalg.det(A)) / 6.0
        F = xt.T @ grad
        P = law(F)
        f[tet] -= V * grad @ P.T
    return f


def _stvk(lam, mu):
    def P(F):
        E = 0.5 * (F.T @ F - np.eye(3))
        return F @ (lam * np.trace(E) * np.eye(3) + 2 * mu * E)
    return P


def _neo(lam, mu):
    def P(F):
        lp = lam + mu
        J = np.linalg.det(F)
        cof = J * np.linalg.inv(F).T
        return mu * F + lp * (J - 1 - mu / lp) * cof
    return P


@pytest.mark.parametrize("material,law", [(StVK, _stvk), (NeoHookean, _neo)])
def test_nodal_forces_equal_p1_fem(mesh, material, law):
    mat = material(**MAT)
    model = ModelBuilder(mesh, mat, precision="float64").finalize("cpu")
    rng = np.random.default_rng(1)
    x = mesh.vertices @ np.array([[1.1, 0.1, 0.0], [-0.05, 0.9, 0.1], [0.0, 0.05, 1.05]]) \
        + 0.02 * rng.standard_normal(mesh.vertices.shape)
    f = model.elastic_forces(x)
    ref = _fem_forces(mesh, x, law(*mat.lame()))
    assert np.allclose(f, ref, rtol=1e-10, atol=1e-8 * np.abs(ref).max())
    # ... and are minus the gradient of the elastic energy (central differences).
    i = 5
    for a in range(3):
        h = 1e-6
        xp, xm = x.copy(), x.copy()
        xp[i, a] += h
        xm[i, a] -= h
        dW = (model.elastic_energy(xp)[0] - model.elastic_energy(xm)[0]) / (2 * h)
        assert np.isclose(-dW, f[i, a], rtol=1e-6, atol=1e-6 * np.abs(f).max())


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


@pytest.mark.parametrize("material", [StVK, NeoHookean])
def test_rigid_motion_gives_no_force(mesh, material):
    model = ModelBuilder(mesh, material(**MAT), precision="float64").finalize("cpu")
    R = _rotation((1, 2, 3), 0.7)
    x = mesh.vertices @ R.T + np.array([3.0, -1.0, 2.0])
    f = model.elastic_forces(x)
    scale = MAT["young"] * 0.25 ** 2
    assert np.abs(f).max() < 1e-9 * scale
    assert abs(model.elastic_energy(x)[0]) < 1e-9 * MAT["young"]


@pytest.mark.parametrize("material", [StVK, NeoHookean, Linear])
def test_patch_test_affine_deformation(mesh, material):
    """Affine x = A X + b: interior forces vanish; boundary forces are the traction P N dA of
    the uniform stress, so they sum to zero and match −P Σ (⅓ n A) per boundary vertex."""
    model = ModelBuilder(mesh, material(**MAT), precision="float64").finalize("cpu")
    A = np.array([[1.05, 0.02, -0.03], [0.01, 0.97, 0.04], [0.02, -0.01, 1.02]])
    x = mesh.vertices @ A.T + np.array([0.1, 0.2, 0.3])
    f = model.elastic_forces(x)
    boundary = np.zeros(mesh.vertex_count, bool)
    boundary[mesh.boundary_faces.ravel()] = True
    scale = MAT["young"] * 0.05 * 0.25 ** 2
    assert np.abs(f[~boundary]).max() < 1e-9 * scale
    assert np.abs(f.sum(axis=0)).max() < 1e-9 * scale
    # Boundary vertex forces: P Σ_faces (n A / 3) with the outward normals.
    X = mesh.vertices
    fb = mesh.boundary_faces
    nA = 0.5 * np.cross(X[fb[:, 1]] - X[fb[:, 0]], X[fb[:, 2]] - X[fb[:, 0]])
    S = np.zeros_like(X)
    for c in range(3):
        np.add.at(S, fb[:, c], nA / 3.0)
    F = A
    lam, mu = model.lam, model.mu
    P = {StVK: _stvk(lam, mu), NeoHookean: _neo(lam, mu),
         Linear: lambda F: lam * np.trace(0.5 * (F + F.T) - np.eye(3)) * np.eye(3)
         + mu * (F + F.T - 2 * np.eye(3))}[material](F)
    assert np.allclose(f, -(S @ P.T), atol=1e-9 * scale)  # f_i = −P Σ_faces ∋ i n A / 3


def test_builder_dispatch_and_3d_only_checks(mesh):
    b = ModelBuilder(mesh, StVK(**MAT), gravity=(0.0, -9.81, 0.0))
    assert isinstance(b, TetModelBuilder)
    with pytest.raises(ValueError, match="3 finite numbers"):
        ModelBuilder(mesh, StVK(**MAT), gravity=(0.0, -9.81))
    with pytest.raises(ValueError, match="plane"):
        ModelBuilder(mesh, StVK(**MAT, plane="stress"))
    with pytest.raises(ValueError, match="2D only"):
        ModelBuilder(mesh, StVK(**MAT), scheme="edge")
    with pytest.raises(ValueError, match="no side"):
        b.fix("east")


# The corpus of inconsistent tet meshes: (vertices beyond the unit tet's four, tets, the error).
# Vertex 4 lies above the face [0, 1, 2] like vertex 3, vertex 5 below it.
ABOVE, BELOW = [0.2, 0.2, 0.5], [0.3, 0.3, -1.0]
BAD_TETS = {
    "inverted": ([], [[0, 2, 1, 3]], r"tet 0 \[0, 2, 1, 3\] is inverted"),
    "degenerate": ([[0.5, 0.0, 0.0]], [[0, 1, 2, 3], [0, 1, 4, 3]],
                   r"tet 1 \[0, 1, 4, 3\] is degenerate"),
    "unused vertex": ([ABOVE], [[0, 1, 2, 3]], "vertex 4 is used by no tet"),
    "repeated": ([], [[0, 1, 2, 3], [1, 2, 0, 3]], r"tet 1 \[1, 2, 0, 3\] repeats tet 0"),
    "same side": ([ABOVE], [[0, 1, 2, 3], [0, 1, 2, 4]], r"tet 1 \[0, 1, 2, 4\] overlaps tet 0"),
    "three on a face": ([ABOVE, BELOW], [[0, 1, 2, 3], [0, 2, 1, 5], [0, 1, 2, 4]],
                        r"tet 2 \[0, 1, 2, 4\] overlaps tet 0"),
}


@pytest.mark.parametrize("bad", sorted(BAD_TETS))
def test_bad_tets_are_refused(bad):
    extra, tets, match = BAD_TETS[bad]
    X = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]] + extra)
    with pytest.raises(ValueError, match=match):
        build_tet_mesh(X, np.array(tets))


def test_tets_on_either_side_of_a_face_are_accepted():
    X = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0], BELOW])
    mesh = build_tet_mesh(X, np.array([[0, 1, 2, 3], [0, 2, 1, 4]]))
    assert mesh.tet_count == 2 and len(mesh.sides["boundary"]) == 6


def test_traction_loads_sum_to_t_times_area():
    mesh = box(2.0, 0.4, 0.3, cells=(4, 2, 2))
    b = ModelBuilder(mesh, StVK(**MAT), precision="float64")
    b.fix("left")
    b.add_traction("right", (0.0, -500.0, 20.0))
    b.add_traction("top", (0.0, 0.0, -30.0), start=0.5)
    model = b.finalize("cpu")
    assert np.allclose(model.external_load(0.0).sum(axis=0), np.array([0, -500, 20]) * 0.12)
    assert np.allclose(model.external_load(1.0).sum(axis=0),
                       np.array([0, -500, 20]) * 0.12 + np.array([0, 0, -30]) * 0.6)
    assert model.fixed_mask.sum() == 3 * 3


def _free_block(material, precision, dt_factor=0.3):
    mesh = _jitter(box(0.4, 0.3, 0.2, cells=(4, 3, 2)), 0.2, seed=3)
    b = ModelBuilder(mesh, material(**MAT), precision=precision)
    X = mesh.vertices
    c = X - X.mean(axis=0)
    # A stretch and a smooth velocity field (spin, shear, bending): the low modes dominate.
    v = c @ np.array([[0.0, 0.3, -0.1], [-0.3, 0.2, 0.4], [0.1, -0.4, 0.0]]).T \
        + 0.5 * np.stack([c[:, 1] ** 2, c[:, 0] * c[:, 2], -c[:, 0] ** 2], axis=1)
    b.set_initial(positions=X @ np.diag([1.03, 0.98, 1.01]).T, velocities=v)
    model = b.finalize("cpu")
    return model, dt_factor * model.critical_dt()


@pytest.mark.parametrize("precision", ["float64", "mixed", "float32"])
def test_free_vibrating_block_conserves_energy_and_momentum(precision):
    """Velocity Verlet on a free stretched, spinning block: the total energy stays in a band
    of 1 % of the energy in motion, without drift; momentum stays zero."""
    model, dt = _free_block(StVK, precision, 0.2)
    solver = Verlet(model)
    s0, s1 = model.state(), model.state()
    solver.init_state(s0)
    solver.init_state(s1)
    e0 = model.energies(s0)
    p0 = (model.mass[:, None] * s0.v.numpy()).sum(axis=0)
    totals = []
    for _ in range(400):
        solver.step(s0, s1, dt)
        s0, s1 = s1, s0
        totals.append(model.energies(s0)["total"]) if _ % 20 == 0 else None
    e = model.energies(s0)
    scale = e0["kinetic"] + e0["elastic"]
    band = (max(totals) - min(totals)) / scale
    assert band < 0.01, band
    assert abs(e["total"] - e0["total"]) / scale < 0.01
    p = (model.mass[:, None] * s0.v.numpy()).sum(axis=0)
    assert np.abs(p - p0).max() < (1e-12 if precision == "float64" else 1e-5) * \
        model.mass.sum()  # (p0 ≈ 0 kg m/s; the speeds are ~0.1 m/s)
    assert e["kinetic"] > 0 and e["elastic"] > 0 and e["min_det_f"] > 0.5


def test_energy_band_shrinks_with_dt():
    """Symplectic Euler's energy band is first order in dt: halving dt about halves it."""
    bands = []
    for factor in (0.4, 0.2):
        model, dt = _free_block(StVK, "float64", factor)
        solver = SymplecticEuler(model)
        s0, s1 = model.state(), model.state()
        totals = []
        steps = int(round(60 * 0.4 / factor))
        for n in range(steps):
            solver.step(s0, s1, dt)
            s0, s1 = s1, s0
            totals.append(model.energies(s0)["total"])
        bands.append(max(totals) - min(totals))
    assert 1.5 < bands[0] / bands[1] < 2.6, bands


def test_critical_dt_predicts_the_stability_limit():
    mesh = box(0.3, 0.3, 0.3, cells=(3, 3, 3))
    b = ModelBuilder(mesh, StVK(**MAT), precision="float64")
    b.fix("left")
    rng = np.random.default_rng(0)
    b.set_initial(velocities=1e-6 * rng.standard_normal((mesh.vertex_count, 3)))
    model = b.finalize("cpu")
    dt_c = model.critical_dt()
    assert np.isclose(dt_c, 2.0 / model.omega_max)

    def grows(dt):
        solver = SymplecticEuler(model)
        s0, s1 = model.state(), model.state()
        for _ in range(1500):
            solver.step(s0, s1, dt)
            s0, s1 = s1, s0
        return not np.all(np.abs(s0.v.numpy()) < 1e-3)  # (NaN once it blew up)

    assert not grows(0.97 * dt_c)
    assert grows(1.05 * dt_c)


def _cantilever(n, material=Linear):
    """L = 1 m, h = b = 0.1 m, E = 1e7 Pa, ν = 0.3; left end clamped, tip load P = 10 N as a
    uniform shear traction on the right end; cells (10 n, n, n)."""
    L, h, P = 1.0, 0.1, 10.0
    mesh = box(L, h, h, cells=(10 * n, n, n), origin=(0.0, -h / 2, -h / 2))
    b = ModelBuilder(mesh, material(young=1e7, poisson=0.3, density=1000.0), precision="float64")
    b.fix("left")
    b.add_traction("right", (0.0, -P / h**2, 0.0))
    model = b.finalize("cpu")
    E, nu, I = 1e7, 0.3, h**4 / 12
    timoshenko = P * L**3 / (3 * E * I) + P * L / (5 / 6 * E / (2 * (1 + nu)) * h * h)
    tip = int(np.argmin(np.abs(mesh.vertices - [L, 0.0, 0.0]).sum(axis=1)))
    return model, tip, timoshenko


def test_cantilever_static_deflection_converges_to_beam_theory():
    """P1 tets lock in bending: the coarse deflection is below Timoshenko's and the error falls
    faster than first order (benchmarks/validation/beam3d.py runs the full study)."""
    from warp_fvm.core.static3d import linear_static

    errors = []
    for n in (2, 4):
        model, tip, ref = _cantilever(n)
        result = linear_static(model, model.external_load(0.0))
        # The static solution is an equilibrium of the device force kernel.
        residual = model.elastic_forces(model.rest + result.u) + model.external_load(0.0)
        assert np.abs(residual[~model.fixed_mask]).max() < 1e-6 * 10.0
        delta = -result.u[tip, 1]
        assert 0 < delta < ref
        assert abs(result.u[tip, 2]) < 1e-9 * delta  # symmetric mesh: no motion in z
        errors.append((ref - delta) / ref)
    assert errors[1] < 0.17, errors  # 15.0 % on 40 × 4 × 4 (3 840 tets, mirrored cells)
    assert np.log2(errors[0] / errors[1]) > 1.0, errors


def test_small_load_stvk_matches_the_linear_static_solution():
    """A damped symplectic-Euler run of the StVK cantilever under a tiny load settles on the
    linear static deflection (small strain: the laws agree)."""
    from warp_fvm.core.static3d import linear_static

    model, tip, _ = _cantilever(1, Linear)
    u_lin = linear_static(model, model.external_load(0.0)).u
    omega1 = 1.875**2 * np.sqrt(1e7 * 0.1**2 / 12 / 1000.0)  # E-B first mode [rad/s]
    b = ModelBuilder(model.mesh, StVK(young=1e7, poisson=0.3, density=1000.0),
                     precision="float64", damping=omega1)  # half the critical c = 2 ω₁
    b.fix("left")
    b.add_traction("right", (0.0, -1000.0, 0.0))
    m = b.finalize("cpu")
    solver = SymplecticEuler(m)
    s0, s1 = m.state(), m.state()
    dt = 0.9 * m.critical_dt()
    for _ in range(int(12.0 / (omega1 * dt))):
        solver.step(s0, s1, dt)
        s0, s1 = s1, s0
    u = s0.x.numpy() - m.rest
    assert np.isclose(u[tip, 1], u_lin[tip, 1], rtol=2e-2), (u[tip, 1], u_lin[tip, 1])


def test_work_of_a_sudden_traction_is_bookkept():
    """Undamped cantilever under a traction switched on at t = 0 (Verlet): kinetic + elastic
    equals the traction's work W to the integrator's accuracy (total = K + U − W stays 0)."""
    from warp_fvm.solvers import RK4

    mesh = box(1.0, 0.1, 0.1, cells=(10, 1, 1))
    for cls, tol in ((Verlet, 2e-3), (RK4, 2e-4)):
        b = ModelBuilder(mesh, StVK(young=1e7, poisson=0.3, density=1000.0),
                         precision="float64")
        b.fix("left")
        b.add_traction("right", (0.0, -1000.0, 0.0))
        model = b.finalize("cpu")
        solver = cls(model)
        s0, s1 = model.state(), model.state()
        solver.init_state(s0)
        solver.init_state(s1)
        dt = 0.3 * model.critical_dt(cls.name)
        worst, work = 0.0, 0.0
        for n in range(600):
            solver.step(s0, s1, dt)
            s0, s1 = s1, s0
            if n % 50 == 49:
                e = model.energies(s0)
                work = max(work, e["work"])
                worst = max(worst, abs(e["total"]))
        assert work > 0 and worst < tol * work, (cls.name, worst, work)


def test_stable_neo_hookean_pushes_an_inverted_tet_back():
    """The stable Neo-Hookean stays finite through J ≤ 0 and restores: an apex pushed through
    the base feels a force back up; its energy is finite and above the rest value."""
    X = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    mesh = build_tet_mesh(X, np.array([[0, 1, 2, 3]]))
    model = ModelBuilder(mesh, NeoHookean(**MAT), precision="float64").finalize("cpu")
    for z in (0.0, -0.5):  # flat (J = 0) and inverted (J < 0)
        x = X.copy()
        x[3, 2] = z
        f = model.elastic_forces(x)
        energy, det = model.elastic_energy(x)
        assert det <= 0 and np.isfinite(energy) and energy > 0
        assert f[3, 2] > 0  # pushed back towards z > 0


def test_too_large_a_step_is_a_failure(tmp_path, capfd):
    """dt above the critical step: the 3D run stops with exit 3 and says the step is unstable."""
    from warp_fvm.cli import main

    code = main(["run", "cantilever_3d", "--out", str(tmp_path / "o"), "--quiet", "--set",
                 "time.dt=2e-3", "--set", "time.duration=0.4", "--set", "time.output_every=5"])
    assert code == 3
    err = capfd.readouterr().err
    assert "simulation failed" in err and "unstable" in err


def _law_kernel3(model):
    from warp_fvm.core.materials import material_class

    law = material_class(model).funcs(wp.float64, 3)
    mat33d = wp.types.matrix((3, 3), wp.float64)

    @wp.kernel(module="unique")
    def evaluate(F: wp.array(dtype=mat33d), dF: wp.array(dtype=mat33d), lam: wp.float64,
                 mu: wp.float64, P: wp.array(dtype=mat33d), psi: wp.array(dtype=wp.float64),
                 dP: wp.array(dtype=mat33d)):
        i = wp.tid()
        P[i] = law.pk1(F[i], lam, mu)
        psi[i] = law.energy(F[i], lam, mu)
        dP[i] = law.dpk1(F[i], dF[i], lam, mu)

    def run(F, dF, lam, mu):
        arrays = [wp.array(a, dtype=mat33d, device="cpu") for a in (F, dF)]
        out = [wp.zeros(len(F), dtype=t, device="cpu") for t in (mat33d, wp.float64, mat33d)]
        wp.launch(evaluate, len(F), inputs=[*arrays, lam, mu, *out], device="cpu")
        return [a.numpy() for a in out]

    return run


@pytest.mark.parametrize("model", ["stvk", "linear", "neo_hookean", "neo_hookean_log"])
def test_3d_laws_pk1_is_the_energy_gradient_and_dpk1_its_derivative(model):
    """3D: P = ∂Ψ/∂F and dP = (∂P/∂F) : dF by central differences; Ψ(I) = 0, P(I) = 0."""
    rng = np.random.default_rng(11)
    F = np.eye(3) + rng.uniform(-0.3, 0.3, (12, 3, 3))
    dF = rng.standard_normal((12, 3, 3))
    lam, mu = StVK(**MAT).lame()
    run = _law_kernel3(model)
    P, psi, dP = run(F, dF, lam, mu)
    h = 1e-6
    for a, b in itertools.product(range(3), range(3)):
        E = np.zeros((3, 3))
        E[a, b] = h
        dpsi = (run(F + E, dF, lam, mu)[1] - run(F - E, dF, lam, mu)[1]) / (2 * h)
        assert np.allclose(P[:, a, b], dpsi, rtol=1e-6, atol=1e-6 * mu)
    Pp = run(F + h * dF, dF, lam, mu)[0]
    Pm = run(F - h * dF, dF, lam, mu)[0]
    assert np.allclose(dP, (Pp - Pm) / (2 * h), rtol=1e-6, atol=1e-5 * mu)
    P0, psi0, _ = run(np.tile(np.eye(3), (1, 1, 1)), np.zeros((1, 3, 3)), lam, mu)
    assert np.abs(P0).max() < 1e-9 * mu and abs(psi0[0]) < 1e-9 * mu
    # Linearisation at I is Hooke's law with the same (λ, μ) for every law.
    _, _, dP0 = run(np.eye(3)[None], dF[:1], lam, mu)
    eps = 0.5 * (dF[0] + dF[0].T)
    assert np.allclose(dP0[0], lam * np.trace(eps) * np.eye(3) + 2 * mu * eps, rtol=1e-9,
                       atol=1e-9 * mu)


# -- per-component fixing and the nonlinear static solve ------------------------------------------
def _validation_module(name):
    """benchmarks/validation/<name>.py, imported with benchmarks/ and validation/ on the path."""
    import importlib
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "benchmarks"
    sys.path[:0] = [str(root), str(root / "validation")]
    try:
        return importlib.import_module(name)
    finally:
        del sys.path[:2]


def _symmetric_bar(material, traction):
    """A 0.5 × 0.2 × 0.2 m bar on three symmetry planes (u_x = 0 on x = 0, u_y = 0 on y = 0,
    u_z = 0 on z = 0, by ``fix_components``) pulled by ``traction`` [Pa] on x = 0.5."""
    b = ModelBuilder(box(0.5, 0.2, 0.2, cells=(5, 2, 2)), material, precision="float64")
    b.fix_components("left", 0)
    b.fix_components("bottom", [1])
    mask = b.fix_components("back", 2)
    b.add_traction("right", (traction, 0.0, 0.0))
    return b, mask


def test_fix_components_give_the_uniaxial_stress_solution():
    from warp_fvm.core.static3d import linear_static, nonlinear_static

    E, nu, t = 1.0e6, 0.3, 1.0e3
    b, mask = _symmetric_bar(Linear(young=E, poisson=nu, density=1000.0), t)
    model = b.finalize("cpu")
    X = model.rest
    assert mask.sum() == len(model.mesh.side_vertices("left")) + len(
        model.mesh.side_vertices("bottom")) + len(model.mesh.side_vertices("back"))
    assert not model.fixed_mask.any() and model.partly_fixed.any()
    load = model.external_load(0.0)
    u = linear_static(model, load).u
    exact = np.column_stack([t / E * X[:, 0], -nu * t / E * X[:, 1], -nu * t / E * X[:, 2]])
    assert np.abs(u - exact).max() < 1e-9 * np.abs(exact).max()
    assert np.all(u[model.fixed_components] == 0.0)
    # a Linear law is affine: Newton converges in one step onto the same solution
    un = nonlinear_static(model, load).u
    assert np.abs(un - u).max() < 1e-7 * np.abs(u).max()
    # the time integrators cannot hold one component: they refuse rather than ignore it
    with pytest.raises(RuntimeError, match="fix_components"):
        SymplecticEuler(model).step(model.state(), model.state(), 1e-6)
    with pytest.raises(ValueError, match="components"):
        b.fix_components("left", 3)
    with pytest.raises(ValueError, match="no side"):
        b.fix_components("nowhere", 0)


def test_nonlinear_static_matches_the_homogeneous_stvk_stretch():
    """StVK uniaxial stress: F = diag(a, c, c) with S₂₂ = 0 and P₁₁ = a S₁₁ = t (a material
    traction); the large stretch (a ≈ 1.25) needs the nonlinear solve."""
    from warp_fvm.core.static3d import linear_static, nonlinear_static

    E, nu = 1.0e6, 0.3
    law = StVK(young=E, poisson=nu, density=1000.0)
    lam, mu = law.lame()
    t = 0.3 * E
    b, _ = _symmetric_bar(law, t)
    model = b.finalize("cpu")
    u = nonlinear_static(model, model.external_load(0.0), increments=3).u
    # the exact stretch: E₂₂ = −λ E₁₁/(2(λ + μ)), a (λ(E₁₁ + 2E₂₂) + 2μE₁₁) = t, by bisection
    def p11(a):
        e11 = 0.5 * (a * a - 1.0)
        e22 = -lam * e11 / (2.0 * (lam + mu))
        return a * (lam * (e11 + 2 * e22) + 2 * mu * e11), e22
    lo, hi = 1.0, 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if p11(mid)[0] < t else (lo, mid)
    a = 0.5 * (lo + hi)
    c = np.sqrt(1.0 + 2.0 * p11(a)[1])
    X = model.rest
    exact = X * np.array([a, c, c]) - X
    assert a > 1.2
    assert np.abs(u - exact).max() < 1e-6 * np.abs(exact).max()
    assert np.abs(linear_static(model, model.external_load(0.0)).u - exact).max() > \
        0.05 * np.abs(exact).max()  # the linear answer is far from it


def test_plane_strain_slab_approaches_csm1():
    """The CSM1 beam extruded one layer, u_z = 0 on both z faces (benchmarks/validation/
    slab3d.py): no z motion, the same tip motion on both faces, and the tip deflection
    approaches Turek & Hron's −66.10 mm as the mesh is refined (P1 tets lock in bending)."""
    slab3d = _validation_module("slab3d")
    coarse, fine = slab3d.solve3d(35, 2), slab3d.solve3d(70, 4)
    paper = slab3d.PAPER["uy"]
    for r in (coarse, fine):
        assert r["uz_max"] == 0.0
        assert r["spread"] < 1e-5 * abs(r["uy"])
        assert r["uy"] < 0.0 and r["ux"] < 0.0
    assert abs(fine["uy"] / paper - 1) < 0.5 * abs(coarse["uy"] / paper - 1)
    assert abs(fine["uy"] / paper - 1) < 0.15


@pytest.mark.parametrize("method", ["symplectic_euler", "verlet", "rk4"])
def test_graph_replay_of_a_tet_model_equals_launches(monkeypatch, method):
    """The 2D chunked graph replay (``Stepper``, as ``sim/run3d.py`` runs) steps a TetModel
    bit for bit as launch by launch, across a traction switched off mid-run."""
    from warp_fvm.sim import simulation
    from warp_fvm.solvers import SOLVERS

    monkeypatch.setattr(simulation, "CAPTURE_CHUNK", 8)
    b = ModelBuilder(box(0.4, 0.1, 0.1, cells=(4, 1, 1)), StVK(**MAT), precision="float32",
                     gravity=(0.0, -9.81, 0.0))
    b.fix("left")
    model = b.finalize("cpu")
    dt = 0.5 * model.critical_dt(method)
    b.add_traction("right", (0.0, 0.0, -1e3), stop=13.5 * dt)
    model = b.finalize("cpu")
    runs = []
    for graphs in (True, False):
        stepper = simulation.Stepper(model, SOLVERS[method](model), dt, use_graph=graphs)
        for n in (3, 21, 8):
            stepper.step(n)
        runs.append((stepper.state.x.numpy(), stepper.state.v.numpy(),
                     stepper.state.clock.numpy(), set(stepper._graphs)))
    (xg, vg, cg, graphs), (xl, vl, cl, none) = runs
    assert graphs == {3, 8, 5} and not none
    assert int(cg[0]) == 32 and np.array_equal(cg, cl)
    assert np.array_equal(xg, xl) and np.array_equal(vg, vl)
    assert np.abs(xg - model.rest).max() > 0  # it moved


def test_cook_membrane_slab_converges_to_the_published_value():
    """The 3D Cook membrane (benchmarks/validation/cook3d.py, a thin slab with free z faces):
    u_y(48, 52) approaches the published 23.96 at about first order or better, nearly uniform
    through the thickness (a thin slab: plane stress)."""
    cook3d = _validation_module("cook3d")
    coarse, fine = cook3d.solve(8), cook3d.solve(16)
    assert coarse["error"] < fine["error"] < 0.0
    assert abs(fine["error"]) < 0.06
    assert np.log2(coarse["error"] / fine["error"]) > 1.2
    for r in (coarse, fine):
        assert 0.0 < r["uy_spread_z"] < 1e-4 * abs(r["uy"])


@pytest.mark.parametrize("precision", ["float32", "mixed", "float64"])
def test_element_stress_is_the_cauchy_stress_of_a_homogeneous_deformation(precision):
    """x = F X on a jittered box: every tet's σ equals F S Fᵀ / det F of StVK, S = λ tr(E) I +
    2μE (3D Lamé constants), to the compute precision's round-off."""
    mesh = _jitter(box(1.0, 0.5, 0.5, cells=(3, 2, 2)), 0.2)
    model = ModelBuilder(mesh, StVK(**MAT), precision=precision).finalize("cpu")
    F = np.array([[1.2, 0.1, 0.0], [0.0, 0.9, 0.05], [0.02, 0.0, 1.1]])
    sigma = model.element_stress(model.rest @ F.T)
    nu, young = MAT["poisson"], MAT["young"]
    lam, mu = young * nu / ((1 + nu) * (1 - 2 * nu)), young / (2 * (1 + nu))
    E = 0.5 * (F.T @ F - np.eye(3))
    expected = F @ (lam * np.trace(E) * np.eye(3) + 2 * mu * E) @ F.T / np.linalg.det(F)
    assert sigma.shape == (mesh.tet_count, 3, 3) and sigma.dtype == np.float64
    rtol = 1e-12 if precision == "float64" else 2e-6
    assert np.abs(sigma - expected).max() <= rtol * np.abs(expected).max()


def test_von_mises_counts_every_shear_component():
    """A pure shear τ in any of the three planes has σ_vm = √3 τ (2D stresses have only xy)."""
    from warp_fvm.core.fields import von_mises

    sigma = np.zeros((3, 3, 3))
    for k, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
        sigma[k, i, j] = sigma[k, j, i] = 2.0
    assert von_mises(sigma) == pytest.approx(2.0 * np.sqrt(3.0), rel=1e-15)


def test_element_diagnostics_refuse_positions_of_another_mesh():
    """A position array of the wrong length would be read past its end by the kernels."""
    model = ModelBuilder(box(1.0, 0.5, 0.5, cells=(2, 1, 1)), StVK(**MAT)).finalize("cpu")
    for bad in (model.rest[:10], model.rest[:, :2], wp.zeros(5, dtype=wp.vec3, device="cpu")):
        for method in (model.element_stress, model.element_fields):
            with pytest.raises(ValueError, match="positions"):
                method(bad)
