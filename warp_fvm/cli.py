"""Command line: ``warp-fvm run SCENE [--device D] [--out DIR] [--set KEY=VALUE]...``.

Exit codes: 0 success; 2 invalid input (one ``error:`` line naming file, key and value);
3 the simulation failed (non-finite state or inverted triangle; frames so far are kept);
130 interrupted (SIGINT or SIGTERM; frames so far are kept).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from pathlib import Path

from . import render_cli
from .errors import SceneError

EXIT_OK, EXIT_INPUT, EXIT_FAILED, EXIT_INTERRUPTED = 0, 2, 3, 130


def _add_device_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--device", default="cpu", help="Warp device: cpu, cuda or cuda:N "
                                                   "(default: cpu)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress line and no summary (warnings and errors still print)")
    p.add_argument("--no-graph", action="store_true",
                   help="launch kernels one by one instead of replaying a captured graph")


EPILOG = """\
exit codes: 0 success; 2 invalid input (one 'error:' line); 3 the simulation
failed (frames up to the failure are kept); 130 interrupted (Ctrl-C, SIGTERM).
'warp-fvm COMMAND --help' describes each command.

examples:
  warp-fvm run                                 # the default scene, into out/<name>
  warp-fvm run traction_release --vtk --set time.duration=1.0
  warp-fvm render out/cantilever_gravity --steps 0,500,900
  warp-fvm resume out/cantilever_gravity"""

RUN_DESCRIPTION = """\
Simulate a scene and print a summary. Writes into DIR (default out/<name>):
  <name>.usd     animated USD stage (unless --no-usd)
  series.csv     per frame: energies [J], min det F, probe displacement [m]
  energy.png     energies against time (unless --no-plot; needs matplotlib)
  run.json       scene and options, for 'warp-fvm resume' and 'warp-fvm render'
  vtk/, <name>.pvd  ParaView time series (with --vtk)"""


SWEEP_DESCRIPTION = """\
Run the variants of a scene together: the meshes of all variants are stacked
and stepped by one set of kernel launches. A --set whose value is a list
sweeps when the key's value is a scalar (material.young=[1e5,1.5e5]) or when
the list holds lists (mesh.cells=[[14,4],[28,8]]); several give the cartesian
product; other --set apply to every variant. time.*, precision, integrator.*,
material.model, gravity and damping must be equal across variants. Writes:
  DIR/<name>_<i>/   series.csv, <name>_<i>.usd (unless --no-usd), run.json
  DIR/sweep.csv     per variant: overrides, steps and the final energies
The first failing variant stops the batch (exit 3, naming the variant)."""


def _parser() -> argparse.ArgumentParser:
    from .scene import DEFAULT_SCENE

    parser = argparse.ArgumentParser(
        prog="warp-fvm",
        description="Dynamic hyperelastic solids in 2D: vertex-centred finite volumes on\n"
                    "triangle meshes, Saint Venant-Kirchhoff, NVIDIA Warp kernels.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    run = sub.add_parser("run", help="simulate a scene and write its outputs",
                         description=RUN_DESCRIPTION,
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("scene", nargs="?", default=DEFAULT_SCENE, metavar="SCENE",
                     help=f"scene file, or the name of a built-in scene (default: {DEFAULT_SCENE})")
    _add_device_flags(run)
    run.add_argument("--out", type=Path, default=None, metavar="DIR",
                     help="output folder (default: out/<name>)")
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
    run.add_argument("--vtk", action="store_true",
                     help="also write a ParaView time series: DIR/vtk/frame_NNNN.vtu and "
                          "DIR/<name>.pvd (displacement, velocity, energy density, stress)")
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
    run.add_argument("--deterministic", action="store_true",
                     help="bit-exact repeats on CUDA (Warp's deterministic atomics; slower). "
                          "CPU runs are deterministic anyway")
    sweep = sub.add_parser("sweep", help="run many variants of a scene batched on one device",
                           description=SWEEP_DESCRIPTION,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    sweep.add_argument("scene", metavar="SCENE", help="scene file or built-in scene name")
    _add_device_flags(sweep)
    sweep.add_argument("--set", dest="overrides", action="append", default=[],
                       metavar="KEY=VALUE", help="override a scene key; a list value sweeps "
                       "(e.g. --set material.young=[1e5,2e5] --set mesh.cells=[[14,4],[28,8]]); "
                       "repeatable")
    sweep.add_argument("--out", type=Path, default=None, metavar="DIR",
                       help="output folder (default: out/<name>_sweep)")
    sweep.add_argument("--no-usd", action="store_true", help="write no USD stages")
    sweep.add_argument("--one-by-one", action="store_true",
                       help="run the variants one after the other instead of batched")
    resume = sub.add_parser("resume", help="continue a run from its last checkpoint",
                            description="Continue the run in DIR (started with "
                                        "--checkpoint-every) from its last checkpoint, with the "
                                        "scene and output options recorded in DIR/run.json; "
                                        "frames written after that checkpoint are dropped.")
    resume.add_argument("dir", type=Path, metavar="DIR", help="the run's output folder")
    _add_device_flags(resume)
    sub.add_parser("scenes", help="list the built-in scenes",
                   description="List the scenes shipped with warp-fvm (name and file); "
                               "'warp-fvm run NAME' runs one.")
    render_cli.add_parser(sub)
    return parser


def quiet_warp() -> None:
    """Keep Warp's banner and module-load lines off the console (warnings still show)."""
    import warp as wp

    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING
    else:  # Warp before 1.19
        wp.config.quiet = True


def _device(name: str):
    import warp as wp

    quiet_warp()
    wp.init()
    try:
        return wp.get_device(name)
    except (RuntimeError, ValueError):
        names = ", ".join(d.alias for d in wp.get_devices())
        raise SceneError(f"device not available (available: {names})", "--device", None,
                         name) from None


class _StopFlag:
    """SIGINT/SIGTERM ask the run to stop after the frame in progress; a second one stops now."""

    def __init__(self):
        self.signal = None

    def __call__(self) -> bool:
        return self.signal is not None

    def handle(self, signum, _frame):
        if self.signal is not None:
            raise KeyboardInterrupt
        self.signal = signal.Signals(signum).name

    def __enter__(self):
        self._previous = {s: signal.signal(s, self.handle) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc):
        for s, handler in self._previous.items():
            signal.signal(s, handler)


def _report(result, source: str, quiet: bool = False, failure: str | None = None) -> int:
    """Print the summary (unless quiet) and the failure or interruption line; the exit code.
    ``failure``: the failure line's text after ``error: `` (default: from ``result.failure``)."""
    if not quiet:
        print(result.summary())
    if result.failure is not None:
        failure = failure or f"{source}: simulation failed at {result.failure}"
        print(f"error: {failure}", file=sys.stderr)
        return EXIT_FAILED
    if result.interrupted:
        print(f"interrupted at step {result.steps}; every completed frame is saved",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK


def cmd_run(args) -> int:
    from .runner import run_scene
    from .scene import load_scene

    from .fields import FIELDS

    if args.checkpoint_every is not None and args.checkpoint_every < 1:
        raise SceneError("must be >= 1", "--checkpoint-every", None, args.checkpoint_every)
    if not args.usd_thickness >= 0.0 or args.usd_thickness == float("inf"):
        raise SceneError("must be a finite number >= 0 [m]", "--usd-thickness", None,
                         args.usd_thickness)
    if args.usd_color not in ("none", *FIELDS):
        raise SceneError(f"unknown field (choose none, {', '.join(FIELDS)})", "--usd-color",
                         None, args.usd_color)
    scene = load_scene(args.scene, args.overrides)
    if args.assembly == "gather" and scene.integrator.method != "symplectic_euler":
        raise SceneError(f"is implemented for symplectic_euler only, not "
                         f"{scene.integrator.method}", "--assembly", None, "gather")
    device = _device(args.device)
    out = args.out if args.out is not None else Path("out") / scene.name
    progress = _progress(args)
    with _StopFlag() as stop:
        result = run_scene(scene, device, out, usd=not args.no_usd,
                           use_graph=False if args.no_graph else None,
                           checkpoint_every=args.checkpoint_every, should_stop=stop,
                           on_frame=progress,
                           deterministic=args.deterministic, keep_frames=False, vtk=args.vtk,
                           usd_thickness=args.usd_thickness,
                           usd_color=None if args.usd_color == "none" else args.usd_color,
                           plot=not args.no_plot, assembly=args.assembly)
    if progress is not None:
        progress.close()
    return _report(result, scene.source, args.quiet)


def cmd_sweep(args) -> int:
    from .batch import expand_sweep, run_sweep

    variants = expand_sweep(args.scene, args.overrides)
    device = _device(args.device)
    out = args.out if args.out is not None else Path("out") / f"{variants[0][0].name}_sweep"
    with _StopFlag() as stop:
        result = run_sweep(variants, device, out, usd=not args.no_usd,
                           use_graph=False if args.no_graph else None,
                           one_by_one=args.one_by_one, should_stop=stop)
    failure = None
    if result.failure is not None:
        i, cause = result.failure
        failure = (f"{variants[i][0].source}: variant {i} ({' '.join(variants[i][1])}): "
                   f"simulation failed at {cause}")
    return _report(result, variants[0][0].source, args.quiet, failure)


def _progress(args):
    from .progress import Progress

    return None if args.quiet else Progress()


def cmd_resume(args) -> int:
    from .runner import resume_run

    device = _device(args.device)
    progress = _progress(args)
    with _StopFlag() as stop:
        result = resume_run(args.dir, device, use_graph=False if args.no_graph else None,
                            should_stop=stop, on_frame=progress, keep_frames=False)
    if progress is not None:
        progress.close()
    return _report(result, str(args.dir), args.quiet)


def cmd_scenes(_args) -> int:
    from .scene import BUILTIN_DIR, builtin_scenes

    for name in builtin_scenes():
        print(f"{name:28s} {BUILTIN_DIR / (name + '.toml')}")
    return EXIT_OK


class _StderrHandler(logging.Handler):
    """``warning: message`` lines on the current sys.stderr."""

    def emit(self, record):
        print(f"{record.levelname.lower()}: {record.getMessage()}", file=sys.stderr)


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    logger = logging.getLogger("warp_fvm")
    if not any(isinstance(h, _StderrHandler) for h in logger.handlers):
        logger.addHandler(_StderrHandler(logging.INFO))
        logger.propagate = False
    try:
        return {"run": cmd_run, "resume": cmd_resume, "sweep": cmd_sweep, "scenes": cmd_scenes,
                "render": render_cli.run}[args.command](args)
    except SceneError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
