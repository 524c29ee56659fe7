"""Pictures of a run with matplotlib (imported inside the functions, drawn on the Agg canvas).

* ``energy_plot``: the energies of series.csv against time [s] (as the seed's Figs. 17–19): top,
  kinetic, elastic, gravity (potential relative to the start), −external work (when tractions
  did work) and the total; bottom, the total alone with its running mean
  mean_k = (1/(k+1)) Σ_{j≤k} total_j on top, on its own scale, and its drift written out.
  Dotted lines mark when tractions are applied (start > 0) and released (finite stop). Long
  series (more samples than twice the pixel columns) are drawn as min/max bands per column.
* ``FramePainter``: the deformed mesh at a frame (seed Figs. 9–16), triangles coloured by a field
  of ``fields.FIELDS`` with a colour bar, black arrows for the vertex velocities and blue
  arrows for the total nodal forces (``fields.nodal_forces``); the rest shape is drawn dashed.
  Colour range, arrow scales and axes are shared by all frames of one painter, so frames compare.
* ``write_animation``: GIF (Pillow) or MP4 (imageio-ffmpeg) of painted frames, via imageio.
"""

from __future__ import annotations

import csv
import logging
import math
from pathlib import Path

import numpy as np

from ..core.fields import FIELDS, eval_fields, nodal_forces
from ..core.mesh import boundary_edges
from ..errors import OutputError, SceneError
from .safefile import atomic_write

log = logging.getLogger("warp_fvm")

FIGSIZE, DPI = (8.0, 4.8), 100  # 800 × 480 px: even sizes, multiples of 16 for video codecs
ARROW_FRACTION = 0.15  # the longest arrow of a painter, as a fraction of the body's rest size
AXES_RECT, COLORBAR_RECT = (0.09, 0.1, 0.74, 0.76), (0.86, 0.1, 0.025, 0.76)  # figure fractions
CMAPS = {"energy": "viridis", "von_mises": "plasma", "det_f": "coolwarm"}


def _figure(figsize=FIGSIZE, layout="constrained"):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=DPI, layout=layout)
    FigureCanvasAgg(fig)
    return fig


# -- energy plot ----------------------------------------------------------------------------------
def read_series(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a series.csv by name, float64, one value per frame."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    data = np.array(rows[1:], dtype=np.float64).reshape(-1, len(rows[0]))
    return {name: data[:, i] for i, name in enumerate(rows[0])}


def envelope(t: np.ndarray, y: np.ndarray, columns: int):
    """Min/max decimation: ``columns`` bins of consecutive samples; per bin its middle time,
    the minimum, maximum and mean of ``y`` (arrays [columns]). None when ``y`` has at most
    2 × columns samples (then draw it as it is)."""
    n = len(y)
    if n <= 2 * columns:
        return None
    starts = np.linspace(0, n, columns + 1).astype(np.int64)[:-1]
    counts = np.diff(np.append(starts, n))
    return (0.5 * (t[starts] + t[starts + counts - 1]), np.minimum.reduceat(y, starts),
            np.maximum.reduceat(y, starts), np.add.reduceat(y, starts) / counts)


def drift(t: np.ndarray, total: np.ndarray) -> tuple[float, float]:
    """(drift [J], duration [s]): the mean total of the last tenth of the frames minus that of
    the first tenth (the band's own oscillation averages out), over the run's duration."""
    k = max(1, len(total) // 10)
    return float(total[-k:].mean() - total[:k].mean()), float(t[-1] - t[0])


def moving_mean(y: np.ndarray, window: int) -> np.ndarray:
    """Mean of ``y`` over the ``window`` samples centred on each (fewer at the ends) [len(y)]."""
    window = max(1, min(int(window), len(y)))
    c = np.concatenate([[0.0], np.cumsum(y, dtype=np.float64)])
    i = np.arange(len(y))
    lo, hi = np.maximum(i - window // 2, 0), np.minimum(i + (window + 1) // 2, len(y))
    return (c[hi] - c[lo]) / (hi - lo)


def _curve(ax, t, y, columns, **style):
    """``y`` as a line; for long series its min/max band per pixel column, with its moving
    mean over 1/32 of the run on top (``style`` has ``color``)."""
    env = envelope(t, y, columns)
    if env is None:
        return ax.plot(t, y, **style)
    tc, lo, hi, _ = env
    ax.fill_between(tc, lo, hi, color=style["color"], alpha=0.25, linewidth=0, zorder=1)
    smooth = envelope(t, moving_mean(y, len(y) // 32), columns)[3]
    return ax.plot(tc, smooth, linewidth=1.0, zorder=2, **style)


def energy_figure(series: dict[str, np.ndarray], scene=None):
    """The energy figure of a series (``read_series``); ``scene`` adds traction marks and title.

    Series longer than twice the plot's width in pixels are drawn as min/max bands per pixel
    column with their moving means (over 1/32 of the run) on top, so that 10⁵ frames stay
    readable; the running mean of the total is drawn over its band, and the drift of the total
    is written in the lower panel (``drift``)."""
    fig = _figure((8.0, 6.0))
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    columns = int(fig.get_figwidth() * fig.dpi * 0.8)  # about the axes' width in pixels
    t, total = series["time"], series["total"]
    _curve(top, t, series["kinetic"], columns, color="C0", label="kinetic")
    _curve(top, t, series["elastic"], columns, color="C1", label="elastic")
    _curve(top, t, series["gravity"], columns, color="C2", label="gravity")
    if np.any(series["external_work"] != 0.0):
        _curve(top, t, -series["external_work"], columns, label="− external work", color="C4")
    _curve(top, t, total, columns, color="k", label="total")
    running = np.cumsum(total) / np.arange(1, len(total) + 1)
    _curve(bottom, t, total, columns, color="0.35", label="total")
    env = envelope(t, running, columns)
    tr, run = (t, running) if env is None else (env[0], env[3])
    bottom.plot(tr, run, color="C3", linewidth=1.6, zorder=5, label="running mean of total")
    change, span = drift(t, total)
    scale = float(np.max(series["kinetic"] + series["elastic"])) or 1.0
    bottom.annotate(f"drift of the total: {change:+.3g} J over {span:.4g} s "
                    f"({100 * change / scale:+.2g} % of max kinetic + elastic)",
                    (0.01, 0.97), xycoords="axes fraction", va="top", fontsize=8,
                    bbox={"boxstyle": "round", "facecolor": "white", "alpha": 0.8,
                          "linewidth": 0.5})
    for tr_ in (scene.tractions if scene is not None else ()):
        for when, what in ((tr_.start, "traction on"), (tr_.stop, "traction released")):
            if 0.0 < when <= t[-1] and math.isfinite(when):
                for ax in (top, bottom):
                    ax.axvline(when, color="0.4", linestyle=":", linewidth=1.2)
                top.annotate(f"{what}\n{when:g} s", (when, 0.0), xycoords=("data", "axes fraction"),
                             xytext=(3, 3), textcoords="offset points", va="bottom", fontsize=8)
    top.set_ylabel("energy [J]")
    top.set_title(f"{scene.name}: energies" if scene is not None else "energies")
    top.legend(loc="best", fontsize=8)
    bottom.set_ylabel("total [J]")
    bottom.set_xlabel("time [s]")
    bottom.legend(loc="lower right", fontsize=8)
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    return fig


def energy_plot(series_csv: str | Path, out_png: str | Path, scene=None) -> Path:
    """Draw series.csv into ``out_png`` (see the module docstring). Needs matplotlib."""
    out_png = Path(out_png)
    figure = energy_figure(read_series(series_csv), scene)
    atomic_write(out_png, lambda f: figure.savefig(f, format="png"))
    return out_png


def write_energy_plot(out_dir: str | Path, scene=None) -> Path | None:
    """``out_dir/energy.png`` from ``out_dir/series.csv``; None (and a logged warning) without
    matplotlib or without a series."""
    out_dir = Path(out_dir)
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        log.warning("energy.png skipped: matplotlib is not installed "
                    "(pip install 'warp-fvm[charts]')")
        return None
    series = out_dir / "series.csv"
    try:
        if not series.exists() or len(read_series(series)["step"]) == 0:
            return None
        return energy_plot(series, out_dir / "energy.png", scene)
    except OutputError:  # a write error (disk full): as for any output
        raise
    except (OSError, ValueError) as exc:  # the run's results stand without their picture
        log.warning(f"energy.png not drawn: {exc}")
        return None


# -- frame pictures -------------------------------------------------------------------------------
class FramePainter:
    """Paints frames of a ``RunFolder`` with scales shared by ``frames`` (frame indices)."""

    def __init__(self, run, frames: list[int], field: str = "energy"):
        if field not in FIELDS:
            raise SceneError(f"unknown field (choose {', '.join(FIELDS)})", "--field", None, field)
        self.run, self.field = run, field
        model = run.model
        self.triangles = run.scene.mesh.triangles
        self.fixed = model.fixed_mask
        self.data = {k: self._frame_data(k) for k in dict.fromkeys(frames)}
        values = np.concatenate([d["values"] for d in self.data.values()])
        if field == "det_f":  # diverging around 1 (no change of area)
            half = max(float(np.abs(values - 1.0).max()), 1e-6)
            self.vmin, self.vmax = 1.0 - half, 1.0 + half
        else:
            self.vmin, self.vmax = 0.0, max(float(values.max()), 1e-12)
        rest = run.scene.mesh.vertices
        self.size = size = float(np.max(rest.max(axis=0) - rest.min(axis=0)))  # [m]
        self.v_max = max(float(max(np.linalg.norm(d["v"], axis=1).max()
                                   for d in self.data.values())), 0.0)
        self.f_max = max(float(max(np.linalg.norm(d["f"], axis=1).max()
                                   for d in self.data.values())), 0.0)
        self.v_scale = ARROW_FRACTION * size / self.v_max if self.v_max > 0 else 0.0
        self.f_scale = ARROW_FRACTION * size / self.f_max if self.f_max > 0 else 0.0
        pts = [rest] + [d["x"] for d in self.data.values()]
        pts += [d["x"] + self.v_scale * d["v"] for d in self.data.values()]
        pts += [d["x"] + self.f_scale * d["f"] for d in self.data.values()]
        lo, hi = np.min([p.min(axis=0) for p in pts], axis=0), np.max([p.max(axis=0) for p in pts],
                                                                     axis=0)
        centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo) + 0.05 * size
        ratio = (AXES_RECT[3] * FIGSIZE[1]) / (AXES_RECT[2] * FIGSIZE[0])  # axes height / width
        half = np.maximum(half, [half[1] / ratio, half[0] * ratio])  # equal scales fill the axes
        self.limits = tuple((c - h, c + h) for c, h in zip(centre, half))
        self._outline = boundary_edges(self.triangles)

    def _frame_data(self, frame: int) -> dict:
        run = self.run
        x, v, t = run.positions(frame), run.velocities(frame), run.time(frame)
        return {"x": x, "v": v, "t": t, "values": eval_fields(run.model, x)[self.field],
                "f": nodal_forces(run.model, x, t)}

    def figure(self, frame: int):
        """The picture of one frame (one of the painter's frames) as a matplotlib Figure."""
        from matplotlib.colors import TwoSlopeNorm

        d = self.data[frame]
        x, rest = d["x"], self.run.scene.mesh.vertices
        # Fixed axes (the limits fit their aspect ratio), so that every frame and every mesh
        # shape has the same layout: title, arrow keys, axes, colour bar.
        fig = _figure(layout=None)
        ax = fig.add_axes(AXES_RECT)
        for a, b in self._outline:
            ax.plot(rest[[a, b], 0], rest[[a, b], 1], color="0.6", linestyle="--", linewidth=0.8)
        norm = TwoSlopeNorm(1.0, self.vmin, self.vmax) if self.field == "det_f" else None
        mesh = ax.tripcolor(x[:, 0], x[:, 1], self.triangles, facecolors=d["values"],
                            cmap=CMAPS[self.field], norm=norm,
                            **({} if norm else {"vmin": self.vmin, "vmax": self.vmax}),
                            edgecolors="0.25", linewidth=0.4)
        label, unit = FIELDS[self.field]
        fig.colorbar(mesh, cax=fig.add_axes(COLORBAR_RECT), label=f"{label} [{unit}]")
        if self.fixed.any():
            ax.plot(x[self.fixed, 0], x[self.fixed, 1], "s", color="0.2", markersize=3,
                    label="fixed")
        for vec, scale, peak, color, name, unit, at in (
                (d["v"], self.v_scale, self.v_max, "black", "velocity", "m/s", 0.25),
                (d["f"], self.f_scale, self.f_max, "tab:blue", "force", "N", 0.62)):
            if scale > 0:
                q = ax.quiver(x[:, 0], x[:, 1], scale * vec[:, 0], scale * vec[:, 1], color=color,
                              angles="xy", scale_units="xy", scale=1.0, width=0.0025,
                              headwidth=4, zorder=3)
                # Key above the axes; with the label west of it, X is the arrow's tail.
                ax.quiverkey(q, at, 0.905, scale * peak, f"{name} {peak:.3g} {unit}",
                             labelpos="W", coordinates="figure", fontproperties={"size": 8})
        ax.set_xlim(*self.limits[0])
        ax.set_ylim(*self.limits[1])
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        fig.suptitle(f"{self.run.scene.name}: frame {frame}, step {self.run.step(frame)}, "
                     f"t = {d['t']:.4g} s", fontsize=10, y=0.975)
        return fig

    def png(self, frame: int, path: str | Path) -> Path:
        path = Path(path)
        figure = self.figure(frame)
        atomic_write(path, lambda f: figure.savefig(f, format="png"))
        return path

    def rgb(self, frame: int) -> np.ndarray:
        """The picture as an RGB image, uint8 [height, width, 3]."""
        fig = self.figure(frame)
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def check_animation(path: str | Path) -> None:
    """Raise ``SceneError`` unless ``write_animation`` can write ``path`` (suffix, imageio,
    imageio-ffmpeg for MP4), so that a run can fail before it paints."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise SceneError("animation must be a .gif or an .mp4 file", "--animate", None, str(path))
    try:
        import imageio  # noqa: F401
    except ImportError:
        raise SceneError("animations need imageio (pip install 'warp-fvm[charts]')",
                         "--animate", None, str(path)) from None
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise SceneError("MP4 needs imageio-ffmpeg (pip install imageio-ffmpeg); "
                             "or write a .gif", "--animate", None, str(path)) from None


def write_animation(path: str | Path, images: list[np.ndarray], fps: float) -> Path:
    """Write images [h, w, 3] as an animated ``.gif`` (looping) or an ``.mp4`` at ``fps`` frames
    per second. Raises ``SceneError`` as ``check_animation`` does."""
    check_animation(path)
    import imageio.v2 as imageio
    import imageio.v3 as iio

    path = Path(path)
    if path.suffix.lower() == ".mp4":
        imageio.mimwrite(path, images, fps=fps, macro_block_size=16)
    else:
        iio.imwrite(path, np.stack(images), extension=".gif", duration=1000.0 / fps, loop=0)
    return path
