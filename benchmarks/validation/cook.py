"""Cook's membrane, the linear plane-stress benchmark (docs/validation.md#7-cooks-membrane).

The panel (0, 0), (48, 44), (48, 60), (0, 44), E = 1, ν = 1/3, x = 0 clamped, a uniform upward
shear 1/16 on x = 48; u_y of the loaded edge's midpoint (48, 52) against 23.96 (Bergan & Felippa
1985; the top corner moves about 25.1). Static: one ``ImplicitEuler`` step of 1e6 s, density
≈ 0. Both strain schemes, n = 2 … 64 (--quick: 16). Writes cook.csv and cook.png into --out.
"""

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/, for harness.py
import harness  # noqa: E402

REFERENCE = 23.96  # vertical displacement of (48, 52), the literature's converged value
POINT = (48.0, 52.0)
YOUNG, POISSON, SHEAR = 1.0, 1.0 / 3.0, 1.0 / 16.0  # [Pa], [-], [Pa]: a resultant of 1 N/m
DT, DENSITY = 1.0e6, 1.0e-12  # [s], [kg/m³]: a static step (inertia negligible)
LEVELS, QUICK_LEVELS, SCHEMES = (2, 4, 8, 16, 32, 64), (2, 4, 8, 16), ("triangle", "edge")
TABLE = harness.Table(("scheme", 8, ""), ("n", 4, ""), ("triangles", 9, ""), ("uy", 10, ".4f"),
                      ("error", 8, ".2%"), ("order", 6, ".2f"), ("seconds", 9, ".3f"),
                      ("restep", 8, ".1e"))  # the CSV columns, their console widths and formats


def cook_mesh(n: int):
    """n × n right-diagonal cells mapped by x = 48 s, y = 44 s + t (44 − 28 s) (sides ``left``,
    ``right``; n even, so that (48, 52) is a vertex)."""
    from warp_fvm import rectangle
    from warp_fvm.core.mesh import build_mesh

    m = rectangle(1.0, 1.0, cells=(n, n), diagonal="right")
    s, t = m.vertices[:, 0], m.vertices[:, 1]
    vertices = np.column_stack([48.0 * s, 44.0 * s + t * (44.0 - 28.0 * s)])
    return build_mesh(vertices, m.triangles, {k: m.side_vertices(k) for k in ("left", "right")})


def solve(n: int, scheme: str, device: str = "cpu") -> dict:
    """The static solution on the n × n mesh: the midpoint's vertical displacement and the
    solve's wall time [s] (kernels compiled beforehand)."""
    import warp_fvm as wf
    from warp_fvm.core.probes import nearest_vertex
    from warp_fvm.solvers.implicit import NewtonOptions

    mesh = cook_mesh(n)
    material = wf.Linear(young=YOUNG, poisson=POISSON, density=DENSITY, plane="stress")
    builder = wf.ModelBuilder(mesh, material, precision="float64", scheme=scheme)
    builder.fix("left")
    builder.add_traction("right", (0.0, SHEAR))
    model = builder.finalize(device)
    solver = wf.ImplicitEuler(model, NewtonOptions(tolerance=1e-10, max_linear=50_000))
    state = model.state()
    solver.init_state(state)
    start = time.perf_counter()
    solver.step(state, state, DT)
    seconds = time.perf_counter() - start
    first = state.x.numpy().copy()
    solver.step(state, state, DT)
    vertex = nearest_vertex(mesh, POINT)
    uy = float(first[vertex, 1] - mesh.vertices[vertex, 1])
    return {"scheme": scheme, "n": n, "triangles": mesh.triangle_count, "uy": uy,
            "error": uy / REFERENCE - 1.0, "seconds": seconds,
            "restep": float(np.abs(state.x.numpy() - first).max())}


def study(levels=LEVELS, schemes=SCHEMES) -> list[dict]:
    """Every scheme on every mesh, with the observed order log2(|e_{n/2}| / |e_n|)."""
    rows = []
    for scheme in schemes:
        solve(2, scheme)  # compiles the kernels outside the timing
        rows += (new := [solve(n, scheme) for n in levels])
        for previous, row in zip([None] + new, new):
            row["order"] = (float(np.log2(abs(previous["error"]) / abs(row["error"])))
                            if previous is not None else float("nan"))
    return rows


def plot(rows: list[dict], path: Path) -> None:
    """|error| [%] against the triangle count, log-log, one line per scheme."""
    fig, ax = harness.figure(figsize=(6, 4))
    for scheme in SCHEMES:
        r = [x for x in rows if x["scheme"] == scheme]
        ax.loglog([x["triangles"] for x in r], [abs(x["error"]) * 100 for x in r], "o-",
                  label=f"{scheme} strain")
    ax.axhline(1.0, color="grey", lw=0.8, ls="--")
    ax.set(xlabel="triangles", ylabel=f"|u_y(48, 52) / {REFERENCE} - 1| [%]",
           title="Cook's membrane, linear plane stress")
    ax.legend()
    harness.save(fig, path)


def main(argv=None):
    args = harness.parser(__doc__, device=False, quick="meshes up to 16 x 16 (seconds)",
                          out="docs").parse_args(argv)
    from warp_fvm import quiet

    quiet()
    rows = study(QUICK_LEVELS if args.quick else LEVELS)
    print(f"Cook's membrane, u_y at {POINT} against {REFERENCE} (float64, CPU)\n"
          f"{TABLE.header()}")
    for r in rows:
        print(TABLE.line(r))
    harness.write_csv(args.out / "cook.csv", rows, TABLE.keys())
    plot(rows, args.out / "cook.png")
    print(f"wrote {args.out / 'cook.csv'}")


if __name__ == "__main__":
    main()
