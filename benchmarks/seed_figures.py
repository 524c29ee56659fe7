"""The frame pictures of docs/seed.md (the seed report's Figs. 9–16 and 21), made with
`warp-fvm run` and `warp-fvm render` from the shipped scenes.

``FIGURES``: Figs. 9–12, 13–16 and 21 as grids of 2 × 2 pictures of 800 × 480 pixels, 256
colours, each picture on its own colour and arrow scales.
"""

import contextlib
import io
import tempfile
from pathlib import Path

import harness

TRACTIONS = ("cantilever_traction", "cantilever_traction_stiff", "cantilever_traction_fine",
             "cantilever_traction_up")
FIGURES = {  # file: the runs (scene, duration [s] or None: its own, exit code, render selection)
    "gravity_steps.png": [("cantilever_gravity", 0.9, 0, dict(steps=[0, 200, 500, 900]))],
    "traction_step500.png": [(name, 0.5, 0, dict(steps=[500])) for name in TRACTIONS],
    "crush_last.png": [("crush", None, 3, None)],  # None: the last frame; 3: inverted triangle
}


def grid(images: list[Path], path: Path) -> Path:
    """The images side by side, two a row (one: alone), as ``path`` with 256 colours."""
    from PIL import Image

    tiles = [Image.open(p).convert("RGB") for p in images]
    (w, h), cols = tiles[0].size, min(2, len(tiles))
    image = Image.new("RGB", (cols * w, h * -(-len(tiles) // cols)), "white")
    for i, tile in enumerate(tiles):
        image.paste(tile, ((i % cols) * w, (i // cols) * h))
    image.quantize(colors=256).save(path, optimize=True)
    return path


def main() -> None:
    args = harness.parser(__doc__.split("\n\n")[0], device=False,
                          out=harness.DOCS / "seed").parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    from warp_fvm import quiet, render
    from warp_fvm.cli import main as cli
    from warp_fvm.io.runfolder import RunFolder

    quiet()
    written = []
    with tempfile.TemporaryDirectory() as tmp:
        for file, runs in FIGURES.items():
            pictures = []
            for scene, duration, code, which in runs:
                run = Path(tmp) / scene
                argv = ["run", scene, "--out", str(run), "--quiet", "--no-plot"] + (
                    [] if duration is None else ["--set", f"time.duration={duration}"])
                with contextlib.redirect_stdout(io.StringIO()), \
                        contextlib.redirect_stderr(io.StringIO()):
                    assert cli(argv) == code  # crush's "simulation failed" line is not news
                which = which or dict(frames=[RunFolder(run).frame_count - 1])
                pictures += render(run, **which, out=Path(tmp) / f"{scene}_p")
            written.append(grid(pictures, args.out / file))
    print("wrote " + ", ".join(str(p) for p in written))


if __name__ == "__main__":
    main()
