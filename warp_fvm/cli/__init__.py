"""Command line: ``warp-fvm run SCENE [--device D] [--out DIR] [--set KEY=VALUE]...``.

Commands: ``run``, ``resume``, ``sweep`` (``run.py``), ``render`` (``render.py``), ``scenes``.
Exit codes: 0 success; 2 invalid input (one ``error:`` line naming file, key and value);
3 the simulation failed (non-finite state or inverted triangle; frames so far are kept);
130 interrupted (SIGINT or SIGTERM; frames so far are kept).
"""

from __future__ import annotations

import argparse
import sys

from ..errors import SceneError
from . import render, run
from .console import EXIT_INPUT, EXIT_INTERRUPTED, install_log_handler

EPILOG = """\
exit codes: 0 success; 2 invalid input (one 'error:' line); 3 the simulation
failed (frames up to the failure are kept); 130 interrupted (Ctrl-C, SIGTERM).
'warp-fvm COMMAND --help' describes each command.

examples:
  warp-fvm run                                 # the default scene, into out/<name>
  warp-fvm run traction_release --vtk --set time.duration=1.0
  warp-fvm render out/cantilever_gravity --steps 0,500,900
  warp-fvm resume out/cantilever_gravity"""

COMMANDS = {"run": run.cmd_run, "resume": run.cmd_resume, "sweep": run.cmd_sweep,
            "scenes": run.cmd_scenes, "render": render.cmd_render}


def version() -> str:
    """``warp-fvm X (warp-lang Y, usd-core Z, Python V)`` from the installed distributions."""
    from importlib import metadata

    def of(dist: str) -> str:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return "not installed"

    from .. import __version__

    return (f"warp-fvm {__version__} (warp-lang {of('warp-lang')}, usd-core {of('usd-core')}, "
            f"Python {sys.version.split()[0]})")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="warp-fvm",
        description="Dynamic hyperelastic solids in 2D: vertex-centred finite volumes on\n"
                    "triangle meshes, Saint Venant-Kirchhoff, NVIDIA Warp kernels.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=version())
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    run.add_parsers(sub)
    render.add_parser(sub)
    return p


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    install_log_handler(quiet=getattr(args, "quiet", False))
    try:
        return COMMANDS[args.command](args)
    except SceneError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
