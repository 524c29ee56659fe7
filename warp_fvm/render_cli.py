"""``warp-fvm render DIR``: PNG pictures (and an animation) of the frames of a run folder.

Bad input (no such folder, a folder without run.json or USD stage, a frame out of range, an
unknown field, an unsupported animation file) raises ``SceneError``: exit 2 with one line.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .errors import SceneError
from .fields import FIELDS

DESCRIPTION = """\
Draw frames of a run: the deformed mesh coloured by a field (with a colour
bar), black arrows for the vertex velocities, blue arrows for the total nodal
forces (elastic + gravity + active tractions; none on fixed vertices), and the
rest shape dashed. Writes OUT/frame_NNNN_FIELD.png per frame.

Frames come from DIR/<name>.usd, the scene from DIR/run.json; forces and fields
are recomputed with the model. The colour range and the arrow scales are shared
by all pictures of one call (keys above each picture). Needs matplotlib
(pip install 'warp-fvm[charts]'); animations need imageio, MP4 imageio-ffmpeg."""

EPILOG = """\
fields:
  energy     elastic energy density [J/m^2]
  von_mises  von Mises stress [Pa] of the Cauchy stress, with
             sigma_zz = lambda tr(E) / det F in plane strain, 0 in plane stress
  det_f      det F, the area ratio (diverging colours around 1)

examples:
  warp-fvm render out/cantilever_gravity --frames 0,50,100
  warp-fvm render out/cantilever_gravity --steps 0,500,900 --field von_mises
  warp-fvm render out/traction_release --animate release.gif --stride 2"""


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``render`` subcommand to an ``argparse`` subparsers object."""
    p = subparsers.add_parser("render", help="draw PNG pictures (and a GIF/MP4) of a run's frames",
                              description=DESCRIPTION, epilog=EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dir", type=Path, metavar="DIR", help="the run's output folder")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--frames", metavar="LIST",
                       help="comma-separated output frame indices, 0 = t = 0 (frame k is row k of "
                            "series.csv); default: the first, middle and last frame")
    which.add_argument("--steps", metavar="LIST",
                       help="comma-separated step numbers instead (each a step that was output)")
    p.add_argument("--field", default="energy", metavar="FIELD",
                   help=f"colour the triangles by {', '.join(FIELDS)} (default: energy)")
    p.add_argument("--out", type=Path, default=None, metavar="OUT",
                   help="folder for the pictures (default: DIR)")
    p.add_argument("--animate", type=Path, default=None, metavar="FILE",
                   help="also write an animation of the frames (every --stride-th, last included) "
                        "to FILE.gif or FILE.mp4")
    p.add_argument("--fps", type=float, default=25.0,
                   help="animation frames per second (default: 25; the run's real speed is "
                        "1 / (dt * output_every))")
    p.add_argument("--stride", type=int, default=1, metavar="N",
                   help="animate every N-th frame (default: 1)")
    return p


def _int_list(text: str, key: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise SceneError("must be comma-separated integers", key, None, text) from None
    if not values:
        raise SceneError("must name at least one frame", key, None, text)
    return values


def run(args) -> int:
    """Render as ``args`` asks (see ``add_parser``); returns the exit code 0."""
    if args.field not in FIELDS:
        raise SceneError(f"unknown field (choose {', '.join(FIELDS)})", "--field", None,
                         args.field)
    if args.stride < 1:
        raise SceneError("must be >= 1", "--stride", None, args.stride)
    if not args.fps > 0:
        raise SceneError("must be > 0", "--fps", None, args.fps)
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise SceneError("rendering needs matplotlib (pip install 'warp-fvm[charts]')") from None
    from .cli import quiet_warp
    from .plots import FramePainter, check_animation, write_animation
    from .runfolder import RunFolder

    if args.animate is not None:
        check_animation(args.animate)

    quiet_warp()
    run_folder = RunFolder(args.dir)
    n = run_folder.frame_count
    if args.steps is not None:
        frames = [run_folder.frame_of_step(s) for s in _int_list(args.steps, "--steps")]
    elif args.frames is not None:
        frames = [run_folder.check_frame(k) for k in _int_list(args.frames, "--frames")]
    else:
        frames = sorted({0, n // 2, n - 1})
    animated = []
    if args.animate is not None:
        animated = list(range(0, n, args.stride))
        if animated[-1] != n - 1:
            animated.append(n - 1)
    painter = FramePainter(run_folder, frames + animated, args.field)
    out = args.dir if args.out is None else args.out
    out.mkdir(parents=True, exist_ok=True)
    written = [painter.png(k, out / f"frame_{k:04d}_{args.field}.png") for k in frames]
    if args.animate is not None:
        written.append(write_animation(args.animate, [painter.rgb(k) for k in animated],
                                       args.fps))
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
