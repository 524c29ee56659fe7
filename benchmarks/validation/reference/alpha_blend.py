"""An experiment for coarse CSM3 meshes: the edge-smoothed strain blended with the node-smoothed
one (αFEM-style), against the P2 reference.

    python benchmarks/validation/reference/alpha_blend.py [--quick] [--alphas A,B,...]

On coarse meshes the edge-smoothed strain (ES) is still too stiff in bending (CSM3 70 × 4:
amplitude −1.9 %, frequency +1.0 % against the reference, docs/validation.md §9). The
node-smoothed strain (NS, Liu et al.'s NS-FEM) is softer than the exact solution: on the median
dual cell of vertex i (area A_i) it is the area average of the triangles' deformation gradients,

    F_i = Σ_{e ∋ i} (A_e/3) F_e / A_i,      F_e = Σ_c x_c ⊗ ∇N_c^e (P1, at rest),

with the energy Σ_i A_i Ψ(F_i), hence the nodal forces (P_i = ∂Ψ/∂F at F_i)

    f_j = −Σ_e (A_e/3) (Σ_{i ∈ e} P_i) ∇N_j^e.

The blend's energy is (1 − α) E_ES + α E_NS (α = 0: the package's edge scheme; α = 1: NS), its
force f = (1 − α) f_ES + α f_NS. f_ES is the package's own kernel (``Model.launch_forces``);
P_i is the package's law (``Material.funcs(float64).pk1``) in a Warp kernel of this script;
F_i and the force are SciPy sparse products (``NodeForces``). Symplectic Euler with the lumped dual mass
(as the package), Δt = 0.9 × 2/ω_max, ω_max by power iteration (``stability.omega_max_of``) on the
blend's rest stiffness (a central difference of f at rest), rounded to a whole number of steps
per 1 ms sample; the tip measured by ``csm3_problem.estimate`` against ``study.reference()``
→ ``alpha_blend.csv`` in this folder (``--name``: another name; ``--alphas 0.175 --meshes
70x4,100x6,100x8,140x8 --name alpha_blend_0175`` made the second table). ``--cost``: the
per-step wall of the package's own step and of the node force as two Warp kernels (what a
package option would add), and from them and ``against.csv`` an estimate of the blend's wall in
the package's loop → ``alpha_blend_cost.csv``. Wall time: this
host-driven loop (numpy each step), not the package's graph-replayed loop: compare only within
the table. A benchmark-side experiment,
not a scheme of the package.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE.parents[1]))
import csm3_problem  # noqa: E402
import harness  # noqa: E402
import study  # noqa: E402

SAFETY = 0.9  # Δt / critical step
DIFF_STEP = 1e-7  # m: central difference of the force for the rest stiffness
MESHES = ((70, 4), (100, 6), (100, 8))
ALPHAS = (0.0, 0.05, 0.1, 0.15, 0.2)
COST_STEPS = 2000  # steps per timed batch of --cost


def pk1_kernel(law):
    """A kernel P[i] = law.pk1(F[i], λ, μ) (float64)."""
    import warp as wp

    pk1 = law.funcs(wp.float64).pk1

    @wp.kernel
    def stress(F: wp.array(dtype=wp.mat22d), lam: wp.float64, mu: wp.float64,
               P: wp.array(dtype=wp.mat22d)):
        i = wp.tid()
        P[i] = pk1(F[i], lam, mu)

    return stress


class NodeForces:
    """f_NS(x) [N], shape [vertex_count, 2], of the module docstring for a one-body model.

    As sparse operators: F_i[a, b] = Σ_k B_b[i, k] x_k[a] with B_b = W D_b (D_b[e, k] = ∂_b N_k^e,
    W[i, e] = (A_e/3)/A_i), so f[:, a] = −Σ_b C_b P[:, a, b] with C_b = (diag(A_i) B_b)ᵀ."""

    def __init__(self, model):
        import scipy.sparse as sp
        import warp as wp

        g, tri = model.geometry, model.triangles
        n, nt = model.vertex_count, len(tri)
        grad = -g.corner / g.triangle_area[:, None, None]  # ∇N_c^e [1/m], [T, 3, 2]
        rows = np.repeat(np.arange(nt), 3)
        w = np.repeat(g.triangle_area / 3.0, 3)
        W = sp.csr_matrix((w / g.dual_area[tri.ravel()], (tri.ravel(), rows)), shape=(n, nt))
        D = [sp.csr_matrix((grad[:, :, b].ravel(), (rows, tri.ravel())), shape=(nt, n))
             for b in range(2)]
        self.B = [(W @ d).tocsr() for d in D]
        self.C = [(sp.diags(g.dual_area) @ b).T.tocsr() for b in self.B]
        self.lam, self.mu = model.lam, model.mu
        self.kernel = pk1_kernel(model.law)
        self.F = wp.zeros(n, dtype=wp.mat22d, device="cpu")
        self.P = wp.zeros(n, dtype=wp.mat22d, device="cpu")
        self.Fv, self.Pv = self.F.numpy(), self.P.numpy()  # views, [n, 2, 2]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        import warp as wp

        for b in range(2):
            self.Fv[:, :, b] = self.B[b] @ x
        wp.launch(self.kernel, len(x), inputs=[self.F, self.lam, self.mu, self.P], device="cpu")
        return -(self.C[0] @ self.Pv[:, :, 0] + self.C[1] @ self.Pv[:, :, 1])


def node_kernels(law):
    """Warp kernels of f_NS (what a package option would launch after the edge kernel):
    ``node_stress`` per vertex i: S_i = A_i P(F_i), F_i = Σ_k x_k ⊗ b_ik (CSR row i of B);
    ``node_force`` per vertex k: f_k −= α Σ_i S_i b_ik (CSR row k of Bᵀ)."""
    import warp as wp

    pk1 = law.funcs(wp.float64).pk1

    @wp.kernel
    def node_stress(x: wp.array(dtype=wp.vec2d), ptr: wp.array(dtype=wp.int32),
                    col: wp.array(dtype=wp.int32), b: wp.array(dtype=wp.vec2d),
                    area: wp.array(dtype=wp.float64), lam: wp.float64, mu: wp.float64,
                    S: wp.array(dtype=wp.mat22d)):
        i = wp.tid()
        F = wp.mat22d()
        for p in range(ptr[i], ptr[i + 1]):
            F += wp.outer(x[col[p]], b[p])
        S[i] = area[i] * pk1(F, lam, mu)

    @wp.kernel
    def node_force(S: wp.array(dtype=wp.mat22d), ptr: wp.array(dtype=wp.int32),
                   row: wp.array(dtype=wp.int32), b: wp.array(dtype=wp.vec2d),
                   alpha: wp.float64, f: wp.array(dtype=wp.vec2d)):
        k = wp.tid()
        s = wp.vec2d()
        for p in range(ptr[k], ptr[k + 1]):
            s += S[row[p]] @ b[p]
        f[k] = f[k] - alpha * s

    return node_stress, node_force


def kernel_cost(nx: int, ny: int, alpha: float, steps: int) -> dict:
    """Per-step wall [s] of the package's own step (``Simulation.step``, mixed precision, the
    CSM3 scene) and of the two node kernels (float64; checked against ``NodeForces``), each
    launched ``steps`` times on the Warp CPU device."""
    import warp as wp

    from warp_fvm import Simulation, parse_scene

    c = csm3_problem.Config(nx, ny, "edge", precision="float64")
    model = Simulation(parse_scene(csm3_problem.scene_dict(c)), "cpu").model
    node = NodeForces(model)
    stress, force = node_kernels(model.law)
    bc = (node.B[0] + 1j * node.B[1]).tocsr()
    bt = bc.T.tocsr()
    arr = (lambda a, t: wp.array(np.ascontiguousarray(a), dtype=t, device="cpu"))
    vec = (lambda m: arr(np.stack([m.data.real, m.data.imag], axis=1), wp.vec2d))
    rows = (arr(bc.indptr.astype(np.int32), wp.int32), arr(bc.indices.astype(np.int32), wp.int32),
            vec(bc))
    cols = (arr(bt.indptr.astype(np.int32), wp.int32), arr(bt.indices.astype(np.int32), wp.int32),
            vec(bt))
    area = arr(model.geometry.dual_area, wp.float64)
    rng = np.random.default_rng(1)
    xs = model.rest + 1e-3 * rng.standard_normal(model.rest.shape)
    x = arr(xs, wp.vec2d)
    S = wp.zeros(model.vertex_count, dtype=wp.mat22d, device="cpu")
    f = wp.zeros(model.vertex_count, dtype=wp.vec2d, device="cpu")

    commands = [wp.launch(stress, model.vertex_count, device="cpu", record_cmd=True,
                          inputs=[x, *rows, area, model.lam, model.mu, S]),
                wp.launch(force, model.vertex_count, inputs=[S, *cols, alpha, f], device="cpu",
                          record_cmd=True)]  # recorded launches: no argument packing per call

    def launch():
        for cmd in commands:
            cmd.launch()

    launch()
    expected = alpha * node(xs)
    assert np.allclose(f.numpy(), expected, rtol=0, atol=1e-9 * np.abs(expected).max())
    node_s = harness.time_batch(lambda: [launch() for _ in range(steps)], 3) / steps
    pkg = csm3_problem.Config(nx, ny, "edge")  # mixed, as the package's CSM3 rows
    sim = Simulation(parse_scene(csm3_problem.scene_dict(pkg, 6e-5, 10.0)), "cpu")
    step_s = harness.time_batch(lambda: sim.step(steps), 3) / steps
    return {"cells": c.cells, "alpha": alpha, "package_step_s": step_s, "node_kernels_s": node_s}


def estimate_wall(cost: dict) -> dict:
    """``cost`` with ``estimated_wall_s`` [s]: what the blend would take in the package's loop,
    the package's measured CSM3 wall (``against.csv``: edge, mixed, 0.9 × critical) × (package
    step + node kernels)/(package step) × (its Δt / the blend's Δt in ``alpha_blend_0175.csv``);
    NaN where either table lacks the mesh. An estimate from measured parts, not a run."""
    ours = {r["cells"]: r for r in study.reread(HERE / "against.csv")
            if r["scheme"] == "edge" and r["precision"] == "mixed" and r["dt_factor"] == 0.9}
    path = HERE / "alpha_blend_0175.csv"
    blend = {r["cells"]: r for r in harness.read_csv(path)} if path.exists() else {}
    wall = float("nan")
    if cost["cells"] in ours and cost["cells"] in blend:
        o = ours[cost["cells"]]
        wall = (o["wall_s"] * (1.0 + cost["node_kernels_s"] / cost["package_step_s"])
                * o["dt"] / float(blend[cost["cells"]]["dt"]))
    return {**cost, "estimated_wall_s": wall}


def run(nx: int, ny: int, alpha: float) -> dict:
    import warp as wp

    from warp_fvm import Simulation, parse_scene
    from warp_fvm.core.stability import omega_max_of

    c = csm3_problem.Config(nx, ny, "edge", precision="float64")
    sim = Simulation(parse_scene(csm3_problem.scene_dict(c)), "cpu")
    model, tip = sim.model, sim.probes[0].vertices[0]
    node = NodeForces(model)
    x_dev = wp.array(model.initial_positions, dtype=model.k.vec2, device="cpu")
    f_dev = wp.zeros(model.vertex_count, dtype=model.k.vec2a, device="cpu")
    x, f = x_dev.numpy(), f_dev.numpy()  # views of the CPU arrays' memory, [n, 2] float64
    assert x.dtype == f.dtype == np.float64 and x.shape == f.shape == (model.vertex_count, 2)

    def force() -> np.ndarray:
        f_dev.zero_()
        model.launch_forces(x_dev, f_dev)
        return f if alpha == 0.0 else (1.0 - alpha) * f + alpha * node(x)

    def stiffness(u: np.ndarray) -> np.ndarray:
        x[:] = model.rest + DIFF_STEP * u
        plus = force().copy()
        x[:] = model.rest - DIFF_STEP * u
        minus = force().copy()
        return (minus - plus) / (2.0 * DIFF_STEP)

    free = ~model.fixed_mask
    omega = omega_max_of(stiffness, model.mass, free)
    every = max(1, int(np.ceil(csm3_problem.SAMPLE * omega / (2.0 * SAFETY) - 1e-9)))
    dt = csm3_problem.SAMPLE / every
    x[:] = model.initial_positions
    total = 1.6 * csm3_problem.PERIOD_GUESS * 1.05
    samples = int(np.ceil(total / csm3_problem.SAMPLE))
    inv_mass = 1.0 / model.mass[free, None]
    load = model.external_load(0.0)[free]
    v = np.zeros((int(free.sum()), 2))
    rest_tip = model.rest[tip].copy()
    t, u = np.zeros(samples + 1), np.zeros((samples + 1, 2))
    start = time.perf_counter()
    for n in range(1, samples + 1):
        for _ in range(every):
            v += dt * inv_mass * (force()[free] + load)
            x[free] += dt * v
        t[n], u[n] = n * csm3_problem.SAMPLE, x[tip] - rest_tip
        if not np.isfinite(u[n]).all():
            break
    wall = time.perf_counter() - start
    est = csm3_problem.estimate(t[:n + 1], u[:n + 1, 0], u[:n + 1, 1])
    return {"cells": c.cells, "alpha": alpha, "omega_max": omega, "dt": dt,
            "steps": n * every, "wall_s": wall, "frequency": est["frequency"],
            "uy_mean": est["uy_mean"], "uy_amplitude": est["uy_amplitude"]}


def main(argv=None) -> None:
    import warp as wp

    p = harness.parser(__doc__, device=False, quick="70 × 4, α = 0 and 0.1")
    p.add_argument("--alphas", default=",".join(f"{a:g}" for a in ALPHAS))
    p.add_argument("--meshes", type=harness.parse_sizes,
                   default=",".join(f"{nx}x{ny}" for nx, ny in MESHES))
    p.add_argument("--name", default="alpha_blend", help="the CSV's name in this folder")
    p.add_argument("--cost", action="store_true",
                   help="time the package's step and the node kernels per step instead")
    a = p.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    if a.cost:
        rows = [estimate_wall(kernel_cost(nx, ny, 0.175, COST_STEPS)) for _, nx, ny in a.meshes]
        for r in rows:
            print(f"{r['cells']:6s} package step {1e6 * r['package_step_s']:.1f} µs, node kernels "
                  f"{1e6 * r['node_kernels_s']:.1f} µs, estimated wall of the blend "
                  f"{r['estimated_wall_s']:.2f} s", flush=True)
        print(f"wrote {harness.write_csv(HERE / f'{a.name}_cost.csv', rows)}")
        return
    ref = study.reference()
    alphas = (0.0, 0.1) if a.quick else [float(s) for s in a.alphas.split(",")]
    meshes = [(70, 4)] if a.quick else [(nx, ny) for _, nx, ny in a.meshes]
    rows = []
    for nx, ny in meshes:
        for alpha in alphas:
            r = study.versus_ref(run(nx, ny, alpha), ref)
            rows.append(r)
            print(f"{r['cells']:6s} α {alpha:<5g} dt {r['dt']:.3e} s: u_y {1e3 * r['uy_mean']:.3f}"
                  f" ± {1e3 * r['uy_amplitude']:.3f} mm ({100 * r['uy_amplitude_vs_ref']:+.2f} %),"
                  f" f {r['frequency']:.5f} Hz ({100 * r['frequency_vs_ref']:+.2f} %), "
                  f"{r['wall_s']:.1f} s", flush=True)
    path = HERE / f"{a.name}{'_quick' if a.quick else ''}.csv"
    print(f"wrote {harness.write_csv(path, rows)}")


if __name__ == "__main__":
    main()
