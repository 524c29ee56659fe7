"""``render``: PNG pictures (and an animation) of the frames of a finished run folder.

Frames come from ``DIR/<name>.usd``, the scene from ``DIR/run.json``; forces and fields are
recomputed with the model (``io/plots.py``). Raises ``SceneError`` for bad input.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..core.fields import FIELDS
from ..errors import SceneError
from .layout import check_out_dir


def render(run_dir: str | Path, *, frames: list[int] | None = None,
           steps: list[int] | None = None, field: str = "energy", out: str | Path | None = None,
           animate: str | Path | None = None, fps: float = 25.0, stride: int = 1) -> list[Path]:
    """Draw frames of the run in ``run_dir``; returns the files written.

    frames: output frame indices (row k of series.csv), or steps: step numbers that were
    output (default: the first, middle and last frame); field: one of ``FIELDS``; out: folder
    of ``frame_NNNN_FIELD.png`` (default ``run_dir``); animate: also write every
    ``stride``-th frame (last included) as a .gif or .mp4 at ``fps`` frames per second; a
    bare file name (``run.gif``, no folder) goes into ``out`` beside the pictures, a path with
    a folder (``./run.gif``, ``/tmp/run.gif``) where it says.
    """
    if field not in FIELDS:
        raise SceneError(f"unknown field (choose {', '.join(FIELDS)})", "--field", None, field)
    if stride < 1:
        raise SceneError("must be >= 1", "--stride", None, stride)
    if not 1e-3 <= fps <= 1e3:
        raise SceneError("must be between 0.001 and 1000 frames per second", "--fps", None, fps)
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise SceneError("rendering needs matplotlib (pip install 'warp-fvm[charts]')") from None
    from ..runtime import quiet
    from .plots import FramePainter, check_animation, write_animation
    from .runfolder import RunFolder
    from .safefile import output_errors

    if animate is not None:
        check_animation(animate)
        folder = os.path.dirname(str(animate))
        if folder:
            check_out_dir(folder, "--animate")
            if not os.path.isdir(folder):
                raise SceneError("its folder does not exist", "--animate", None, str(animate))
    quiet()
    run_dir = Path(run_dir)
    run_folder = RunFolder(run_dir)
    n = run_folder.frame_count
    if steps is not None:
        chosen = [run_folder.frame_of_step(s) for s in steps]
    elif frames is not None:
        chosen = [run_folder.check_frame(k) for k in frames]
    else:
        chosen = sorted({0, n // 2, n - 1})
    animated = []
    if animate is not None:
        animated = list(range(0, n, stride))
        if animated[-1] != n - 1:
            animated.append(n - 1)
    out = run_dir if out is None else check_out_dir(out, "--out")
    painter = FramePainter(run_folder, chosen + animated, field)
    with output_errors(out):
        out.mkdir(parents=True, exist_ok=True)
    if animate is not None and not os.path.dirname(str(animate)):
        animate = out / str(animate)
    written = [painter.png(k, out / f"frame_{k:04d}_{field}.png") for k in chosen]
    if animate is not None:
        with output_errors(animate):
            written.append(write_animation(animate, [painter.rgb(k) for k in animated], fps))
    return written
