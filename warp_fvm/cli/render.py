"""``warp-fvm render DIR``: PNG pictures (and an animation) of the frames of a run folder.

The command parses its flags and calls ``warp_fvm.render`` (``io/render.py``). Bad input (no
such folder, a folder without run.json or USD stage, a frame out of range, an unknown field, an
unsupported animation file) raises ``SceneError``: exit 2 with one line.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import SceneError

FIELDS = ("energy", "von_mises", "det_f")  # core.fields.FIELDS (not imported: it loads Warp)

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
    p.add_argument("--animate", default=None, metavar="FILE",
                   help="also write an animation of the frames (every --stride-th, last included) "
                        "to FILE.gif or FILE.mp4; a bare name (run.gif) goes into OUT beside the "
                        "pictures, ./run.gif into the current folder")
    p.add_argument("--fps", type=float, default=25.0,
                   help="animation frames per second (default: 25; the run's real speed is "
                        "1 / (dt * output_every), the USD stage's framesPerSecond)")
    p.add_argument("--stride", type=int, default=1, metavar="N",
                   help="animate every N-th frame (default: 1)")
    return p


def _int_list(text: str | None, key: str) -> list[int] | None:
    if text is None:
        return None
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise SceneError("must be comma-separated integers", key, None, text) from None
    if not values:
        raise SceneError("must name at least one frame", key, None, text)
    return values


def cmd_render(args) -> int:
    """Render as ``args`` asks (see ``add_parser``); returns the exit code 0."""
    from ..io.render import render
    from ..runtime import quiet
    from .console import init_warp

    quiet()
    init_warp(keep_cuda_notices=False)  # pictures are drawn on the CPU
    written = render(args.dir, frames=_int_list(args.frames, "--frames"),
                     steps=_int_list(args.steps, "--steps"), field=args.field, out=args.out,
                     animate=args.animate, fps=args.fps, stride=args.stride)
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
