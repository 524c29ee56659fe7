"""``warp-fvm run`` of a 3D scene (``sim/run3d.py``): the options that apply, and a clear exit 2
for the 2D-only ones."""

from __future__ import annotations

from pathlib import Path

from .. import interrupts
from ..errors import SceneError
from .console import Progress, report, select_device


def two_d_only_flags(args) -> list[str]:
    """The 2D-only command-line options that ``args`` sets."""
    flags = [("--usd-thickness", args.usd_thickness != 0.0),
             ("--checkpoint-every", args.checkpoint_every is not None),
             ("--assembly", args.assembly != "atomic"), ("--stepping", args.stepping == "resident"),
             ("--deterministic", args.deterministic)]
    return [name for name, on in flags if on]


def cmd_run3d(scene, args) -> int:
    """Run a ``Scene3D`` from the CLI arguments of ``warp-fvm run``."""
    from ..io.layout import check_out_dir
    from ..sim.run3d import run_scene3d
    from ..sim.runner import OutputOptions

    bad = two_d_only_flags(args)
    if bad:
        raise SceneError(f"is a 2D option; this scene's mesh is tetrahedral (3D) and runs "
                         f"without it", bad[0], None)
    out = check_out_dir(args.out if args.out is not None else Path("out") / scene.name)
    device = select_device(args.device)
    progress = None if args.quiet else Progress()
    outputs = OutputOptions(usd=not args.no_usd, vtk=args.vtk, vtk_compress=args.vtk_compress,
                            plot=not args.no_plot,
                            usd_color=None if args.usd_color == "none" else args.usd_color)
    result = run_scene3d(scene, device, out, outputs=outputs, overwrite=args.overwrite,
                         on_frame=progress, should_stop=interrupts.requested)
    if progress is not None:
        progress.close()
    return report(result, scene.source, args.quiet)
