"""``warp-fvm run``, ``resume`` and ``scenes``, and the parsers of these and of ``sweep``
(``sweep.py``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from .. import interrupts
from ..errors import SceneError
from .console import EXIT_OK, Progress, report, select_device

RUN_DESCRIPTION = """\
Simulate a scene and print a summary. Writes into DIR (default out/<name>):
  <name>.usd     animated USD stage (unless --no-usd), frame k at time code k,
                 real speed; its frames are value clips in <name>_clips/
  series.csv     per frame: energies [J], min det F, probe displacements [m]
  energy.png     energies against time (unless --no-plot; needs matplotlib)
  run.json       scene and options, for 'warp-fvm resume' and 'warp-fvm render'
  vtk/, <name>.pvd  ParaView time series (with --vtk)
Progress goes to stderr: a redrawn line on a terminal, else a line every 10 s.
One run per folder: DIR is locked while the run writes (a second run there exits
2 naming the holder), and a DIR holding another run is refused unless
--overwrite, which deletes that run's files first (only those)."""


SWEEP_DESCRIPTION = """\
Run the variants of a scene together: the meshes of all variants are stacked
and stepped by one set of kernel launches. A --set whose value is a list
sweeps when the key's value is a scalar (material.young=[1e5,1.5e5]) or when
the list holds lists (mesh.cells=[[14,4],[28,8]]); several give the cartesian
product; other --set apply to every variant. time.*, precision, integrator.*,
material.model, gravity and damping must be equal across variants. Writes:
  DIR/<name>_<i>/   series.csv, <name>_<i>.usd (unless --no-usd), run.json
  DIR/sweep.csv     per variant: overrides, steps and the final energies
The first failing variant stops the batch (exit 3, naming the variant).

Farmed (--workers N, --cluster ADDRESS or --batch-size B; needs the [cluster]
extra for Dask): the variants are split into batches, each stacked and run as
one task (on a Dask worker, its own device); each variant ends on its own:
DIR/<name>_<i>/result.json, a row in DIR/sweep.csv as it ends (status done,
failed, error or missing, and the reason), DIR/sweep.json (the plan). A
variant that fails physically fails alone; a batch whose task raised or whose
worker died is retried on another worker (--retries times), then its variants
are 'error'. Exit 3 once all have ended if any failed or errored (each named
on stderr and in sweep.csv); 130 when interrupted, every ended variant kept:
'warp-fvm sweep --resume DIR' runs what is missing (also the 'error' ones)."""


def add_device_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--device", default="cpu", help="Warp device: cpu, cuda or cuda:N "
                                                   "(default: cpu)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress line and no summary (warnings and errors still print)")
    p.add_argument("--no-graph", action="store_true",
                   help="launch kernels one by one instead of replaying a captured graph")


def add_parsers(sub) -> None:
    """Add ``run``, ``sweep``, ``resume`` and ``scenes`` to an argparse subparsers object."""
    from ..io.scene import DEFAULT_SCENE

    run = sub.add_parser("run", help="simulate a scene and write its outputs",
                         description=RUN_DESCRIPTION,
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("scene", nargs="?", default=DEFAULT_SCENE, metavar="SCENE",
                     help=f"scene file, or the name of a built-in scene (default: {DEFAULT_SCENE})")
    add_device_flags(run)
    run.add_argument("--out", default=None, metavar="DIR",
                     help="output folder (default: out/<name>)")
    run.add_argument("--overwrite", action="store_true",
                     help="replace the run already in DIR: delete its files (run.json, "
                          "series.csv, checkpoint.npz, energy.png, the USD stage and its clips, "
                          "the VTU series, rendered frames; nothing else) before this run")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a scene key by dotted path, the value parsed as TOML "
                          "(e.g. --set material.young=1.5e5 --set mesh.cells=[28,8]); repeatable")
    run.add_argument("--no-usd", action="store_true", help="write no USD stage")
    run.add_argument("--usd-thickness", type=float, default=0.0, metavar="T",
                     help="extrude the USD mesh to a closed slab T metres thick (top, bottom and "
                          "side walls, normals outward), for renderers (default: 0, flat)")
    run.add_argument("--usd-color", default="none", metavar="FIELD",
                     help="add a per-face displayColor to the stage from energy, von_mises or "
                          "det_f (viridis over the field's range across the run; default: none)")
    run.add_argument("--usd-fps", type=float, default=None, metavar="F",
                     help="output frames per simulated second (24, 30, 60, ...): sets the output "
                          "stride to the whole number of steps nearest 1 / (F dt) in place of "
                          "time.output_every, and warns when dt cannot give F exactly (the stage "
                          "always plays at real speed); scene key time.usd_fps")
    run.add_argument("--vtk", action="store_true",
                     help="also write a ParaView time series: DIR/vtk/frame_NNNN.vtu and "
                          "DIR/<name>.pvd (displacement, velocity, energy density, stress)")
    run.add_argument("--vtk-compress", choices=("none", "zlib"), default="none",
                     help="VTU arrays as raw binary (none, the default: fastest) or zlib "
                          "compressed (smaller files, several times slower to write)")
    run.add_argument("--no-plot", action="store_true",
                     help="do not draw DIR/energy.png (drawn only when matplotlib is installed)")
    run.add_argument("--checkpoint-every", type=int, default=None, metavar="N",
                     help="save the full state every N output frames (and on interruption), "
                          "so that 'warp-fvm resume DIR' can continue the run")
    run.add_argument("--assembly", choices=("atomic", "gather"), default="atomic",
                     help="nodal force assembly: 'atomic' (per-triangle scatter with atomics, "
                          "two kernels per step) or 'gather' (one fused kernel per step, each "
                          "vertex sums its triangles in a fixed order: deterministic on CUDA; "
                          "symplectic_euler only)")
    run.add_argument("--stepping", choices=("auto", "resident", "launches"), default="auto",
                     help="'resident' advances all steps of an output frame in one launch "
                          "(one thread block per body; small meshes), 'launches' one launch "
                          "per phase; 'auto' (default) picks resident where it is faster")
    run.add_argument("--deterministic", action="store_true",
                     help="bit-exact repeats on CUDA (Warp's deterministic atomics; slower). "
                          "CPU runs are deterministic anyway")
    sweep = sub.add_parser("sweep", help="run many variants of a scene batched on one device",
                           description=SWEEP_DESCRIPTION,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    sweep.add_argument("scene", nargs="?", default=None, metavar="SCENE",
                       help="scene file or built-in scene name (not with --resume)")
    add_device_flags(sweep)
    sweep.add_argument("--set", dest="overrides", action="append", default=[],
                       metavar="KEY=VALUE", help="override a scene key; a list value sweeps "
                       "(e.g. --set material.young=[1e5,2e5] --set mesh.cells=[[14,4],[28,8]]); "
                       "repeatable")
    sweep.add_argument("--out", default=None, metavar="DIR",
                       help="output folder (default: out/<name>_sweep)")
    sweep.add_argument("--no-usd", action="store_true", help="write no USD stages")
    sweep.add_argument("--one-by-one", action="store_true",
                       help="run the variants one after the other instead of batched")
    farm = sweep.add_argument_group("farmed sweeps (batches as Dask tasks; see above)")
    farm.add_argument("--workers", type=int, default=None, metavar="N",
                      help="start a local Dask cluster of N worker processes, one device each")
    farm.add_argument("--cluster", default=None, metavar="ADDRESS",
                      help="run on the Dask scheduler at ADDRESS (tcp://host:8786 or a "
                           "scheduler file); DIR must be on a file system the workers share")
    farm.add_argument("--gpus-per-worker", type=int, default=1, metavar="G",
                      help="with --device cuda: GPUs per worker, one batch on each at once "
                           "(default: 1)")
    farm.add_argument("--batch-size", type=int, default=None, metavar="B",
                      help="variants per batch (default: a task long enough that its fixed "
                           "cost stays under 5 %%, at least 3e5 triangles on a GPU, at most an "
                           "equal share of the workers; docs/scaling.md); without "
                           "--workers/--cluster the batches run here one after another")
    farm.add_argument("--retries", type=int, default=2, metavar="R",
                      help="tries again of a batch that raised or lost its worker (default: 2)")
    farm.add_argument("--resume", type=Path, default=None, metavar="DIR",
                      help="continue the farmed sweep in DIR: run the variants without a "
                           "result (the scene and --set come from DIR/sweep.json)")
    resume = sub.add_parser("resume", help="continue a run from its last checkpoint",
                            description="Continue the run in DIR (started with "
                                        "--checkpoint-every) from its last checkpoint, with the "
                                        "scene and output options recorded in DIR/run.json; "
                                        "frames written after that checkpoint are dropped, so "
                                        "that even after a hard kill the files end up equal to "
                                        "those of an uninterrupted run. A run stopped before "
                                        "its first checkpoint starts over. The checkpoint must "
                                        "belong to DIR/run.json (exit 2 otherwise).")
    resume.add_argument("dir", metavar="DIR", help="the run's output folder")
    add_device_flags(resume)
    sub.add_parser("scenes", help="list the built-in scenes",
                   description="List the scenes shipped with warp-fvm, each with the first "
                               "sentence of its file's leading comment; 'warp-fvm run NAME' "
                               "runs one.")


def cmd_run(args) -> int:
    from ..core.fields import FIELDS
    from ..io.checkpoint import MAX_THICKNESS
    from ..io.layout import check_out_dir
    from ..io.scene import load_scene
    from ..sim.runner import ExecutionOptions, OutputOptions, RunControl, run_scene

    if args.checkpoint_every is not None and args.checkpoint_every < 1:
        raise SceneError("must be >= 1", "--checkpoint-every", None, args.checkpoint_every)
    if not 0.0 <= args.usd_thickness <= MAX_THICKNESS:
        raise SceneError(f"must be a number in [0, {MAX_THICKNESS:g}] [m] (the stage's float32 "
                         f"points hold ±T/2)", "--usd-thickness", None, args.usd_thickness)
    if args.usd_color not in ("none", *FIELDS):
        raise SceneError(f"unknown field (choose none, {', '.join(FIELDS)})", "--usd-color",
                         None, args.usd_color)
    for flag, value, idle, hint in (  # an output option whose output is off would do nothing
            ("--vtk-compress", args.vtk_compress, args.vtk_compress != "none" and not args.vtk,
             "add --vtk"),
            ("--usd-color", args.usd_color, args.usd_color != "none" and args.no_usd,
             "drop --no-usd"),
            ("--usd-thickness", args.usd_thickness, args.usd_thickness != 0.0 and args.no_usd,
             "drop --no-usd")):
        if idle:
            raise SceneError(f"does nothing without its output ({hint})", flag, None, value)
    if args.usd_fps is not None and not (0.0 < args.usd_fps < float("inf")):
        raise SceneError("must be a finite number > 0 [frames per simulated second]",
                         "--usd-fps", None, args.usd_fps)
    if not str(args.scene).strip():
        raise SceneError("must name a scene file or a built-in scene", "SCENE", None, args.scene)
    scene = load_scene(args.scene, args.overrides, usd_fps=args.usd_fps)
    if getattr(scene, "dim", 2) == 3:  # a tetrahedral mesh (cli/run3d.py)
        from .run3d import cmd_run3d

        return cmd_run3d(scene, args)
    if args.assembly == "gather" and scene.integrator.method != "symplectic_euler":
        raise SceneError(f"is implemented for symplectic_euler only, not "
                         f"{scene.integrator.method}", "--assembly", None, "gather")
    if args.assembly == "gather" and scene.scheme != "triangle":
        raise SceneError(f"is implemented for the triangle scheme only, not scheme.strain = "
                         f"{scene.scheme}", "--assembly", None, "gather")
    if args.stepping == "resident":
        _check_resident(scene, args)
    out = check_out_dir(args.out if args.out is not None else Path("out") / scene.name)
    device = select_device(args.device)
    progress = None if args.quiet else Progress()
    outputs = OutputOptions(usd=not args.no_usd, vtk=args.vtk, usd_thickness=args.usd_thickness,
                            usd_color=None if args.usd_color == "none" else args.usd_color,
                            plot=not args.no_plot, vtk_compress=args.vtk_compress)
    execution = ExecutionOptions(use_graph=False if args.no_graph else None,
                                 deterministic=args.deterministic, assembly=args.assembly,
                                 stepping=args.stepping)
    result = run_scene(scene, device, out, outputs=outputs, execution=execution,
                       control=RunControl(checkpoint_every=args.checkpoint_every,
                                          should_stop=interrupts.requested, on_frame=progress,
                                          keep_frames=False),
                       overwrite=args.overwrite)
    if progress is not None:
        progress.close()
    return report(result, scene.source, args.quiet)


def _check_resident(scene, args) -> None:
    """SceneError (``--stepping``) unless the scene can run block-resident."""
    from ..core.precision import get_precision
    from ..solvers.resident import CAPACITIES, RESIDENT, capacity

    method = scene.integrator.method
    if method not in RESIDENT:
        raise SceneError(f"resident stepping runs the explicit solvers, not {method}",
                         "--stepping", None, "resident")
    if capacity(scene.mesh.vertex_count, get_precision(scene.precision)) is None:
        raise SceneError(f"resident stepping holds at most {CAPACITIES[-1]} vertices per body "
                         f"(this mesh has {scene.mesh.vertex_count})", "--stepping", None,
                         "resident")
    if args.deterministic or args.assembly != "atomic":
        raise SceneError("resident stepping excludes --deterministic and --assembly gather",
                         "--stepping", None, "resident")


def cmd_resume(args) -> int:
    from ..sim.runner import RunControl, resume_run

    from ..io.layout import check_out_dir

    if not args.dir.strip():
        raise SceneError("must name a run folder", "DIR", None, args.dir)
    check_out_dir(args.dir, "DIR")  # (writable: a resume writes there)
    device = select_device(args.device)
    progress = None if args.quiet else Progress()
    result = resume_run(args.dir, device, use_graph=False if args.no_graph else None,
                        control=RunControl(should_stop=interrupts.requested, on_frame=progress,
                                           keep_frames=False))
    if progress is not None:
        progress.close()
    return report(result, str(args.dir), args.quiet)


def cmd_scenes(_args) -> int:
    from ..io.scene import BUILTIN_DIR, builtin_scenes, scene_description

    names = builtin_scenes()
    width = max(map(len, names)) + 2
    for name in names:
        print(f"{name:{width}s}{scene_description(BUILTIN_DIR / (name + '.toml'))}")
    print(f"(files in {BUILTIN_DIR}; 'warp-fvm run NAME' runs one)")
    return EXIT_OK
