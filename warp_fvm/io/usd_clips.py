"""The frames of a streamed USD stage as value clips: chunk layers that are final once closed.

A stage ``DIR/<stem>.usd`` keeps its frames in ``DIR/<stem>_clips/``:

* ``manifest.usda``: the time-sampled attributes of the mesh prim, declared without values (USD
  reads it instead of opening every clip to learn what they hold);
* ``chunk_00000.usdc``, ``chunk_00001.usdc``, …: the time samples of consecutive frames, each at
  its own time code (clip time = stage time, so a chunk reads alone as well), frames
  ``[start, start + count)``.

The top-level stage lists the chunks in its ``clips`` metadata (``assetPaths``, ``active`` =
(first frame, chunk index)), so USD (usdview, Omniverse, Houdini, Blender's importer, ``usdcat
--flatten``) composes them into one animation. Only the open chunk is in memory; it is saved
(beside, then renamed) every few seconds and when it is full, after which it never changes
(except once at the end, when ``displayColor`` is recoloured over the range of the whole run).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from ..errors import OutputError, SceneError
from .safefile import fsync_path, is_usd_error, output_errors, remove_quietly

CHUNK_BYTES = 4 * 2**20  # target size of a chunk [bytes]: ~25 frames of a 10k-triangle mesh
MAX_CHUNK_FRAMES = 1000
MANIFEST = "manifest.usda"
RANGE_KEY, COLOR_RANGE_KEY = "fieldRange", "colorRange"  # chunk customLayerData: [lo, hi]


def clip_folder(stage_path: Path) -> Path:
    """``DIR/<stem>_clips`` of the stage ``DIR/<stem>.usd``."""
    return stage_path.with_name(f"{stage_path.stem}_clips")


def chunk_name(index: int) -> str:
    return f"chunk_{index:05d}.usdc"


def replace_file(tmp: Path, target: Path) -> None:
    """Rename ``tmp`` onto ``target``; a layer of ``target`` open in this process is reloaded,
    so that readers in the same process see the new content."""
    from pxr import Sdf

    with output_errors(target):
        os.replace(tmp, target)
    layer = Sdf.Layer.Find(str(target.resolve()))
    if layer is not None:
        layer.Reload(True)


def export(layer, tmp: Path, target: Path, durable: bool = False) -> None:
    """Write ``layer`` to ``tmp`` and rename it onto ``target`` (``fsync`` first when
    ``durable``); a write error raises ``OutputError`` and leaves no ``tmp`` behind."""
    try:
        with output_errors(target):
            if not layer.Export(str(tmp)):
                raise OutputError(target, "OpenUSD could not write the layer")
        if durable:
            fsync_path(tmp)
        replace_file(tmp, target)
    except BaseException:
        remove_quietly(tmp)
        raise


def _prim_specs(layer, prim_path: str):
    """``over`` specs of ``/World`` and the mesh prim in ``layer``; returns the mesh prim spec."""
    from pxr import Sdf

    spec = Sdf.CreatePrimInLayer(layer, prim_path)
    path = spec.path
    while path != Sdf.Path.absoluteRootPath:
        layer.GetPrimAtPath(path).specifier = Sdf.SpecifierOver
        path = path.GetParentPath()
    return spec


def new_layer(prim_path: str, attributes: dict):
    """An anonymous crate layer with ``over`` specs of the mesh prim and its ``attributes``
    ({name: (Sdf value type, custom)}), no values."""
    from pxr import Sdf

    layer = Sdf.Layer.CreateAnonymous(".usdc")
    spec = _prim_specs(layer, prim_path)
    for name, (type_name, custom) in attributes.items():
        Sdf.AttributeSpec(spec, name, type_name, Sdf.VariabilityVarying, custom)
    return layer


def write_manifest(folder: Path, prim_path: str, attributes: dict) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    layer = new_layer(prim_path, attributes)
    export(layer, folder / f".{MANIFEST}.partial.usda", folder / MANIFEST)


@dataclass
class Chunk:
    """One chunk: frames ``start`` .. ``start + count − 1``; ``layer`` while open (None once
    closed); ``field_range`` of the coloured field over its frames, ``color_range`` the range
    its colours were computed with; ``saved``: a file exists for it."""

    index: int
    start: int
    count: int = 0
    layer: object = None
    saved: bool = False
    dirty: bool = False
    field_range: tuple[float, float] | None = None
    color_range: tuple[float, float] | None = None

    def save(self, folder: Path, durable: bool = False) -> None:
        """Write the open layer to its file (beside, then renamed), with its ranges."""
        from pxr import Gf

        data = dict(self.layer.customLayerData)
        for key, value in ((RANGE_KEY, self.field_range), (COLOR_RANGE_KEY, self.color_range)):
            if value is not None:
                data[key] = Gf.Vec2d(float(value[0]), float(value[1]))
        data["firstFrame"], data["frameCount"] = self.start, self.count
        self.layer.customLayerData = data
        export(self.layer, folder / f".{chunk_name(self.index)}.partial.usdc",
               folder / chunk_name(self.index), durable)
        self.saved, self.dirty = True, False


def read_chunk(folder: Path, index: int, start: int):
    """A closed chunk from its file: (Chunk without layer, its layer opened anonymously)."""
    from pxr import Sdf

    path = folder / chunk_name(index)
    try:
        layer = Sdf.Layer.OpenAsAnonymous(str(path)) if path.is_file() else None
    except Exception as exc:  # noqa: BLE001 (Tf.ErrorException: a damaged file)
        if not is_usd_error(exc):
            raise
        layer = None
    if layer is None:
        raise SceneError("cannot read this chunk of the USD stage (missing or damaged): "
                         "cannot continue the stage", str(path))
    data = dict(layer.customLayerData)
    chunk = Chunk(index, start, int(data.get("frameCount", 0)), None, True,
                  field_range=_pair(data.get(RANGE_KEY)),
                  color_range=_pair(data.get(COLOR_RANGE_KEY)))
    return chunk, layer


def _pair(value) -> tuple[float, float] | None:
    return None if value is None else (float(value[0]), float(value[1]))


def frames_per_chunk(frame_bytes: int) -> int:
    """Frames in one chunk of about ``CHUNK_BYTES`` (1 to ``MAX_CHUNK_FRAMES``)."""
    return int(min(MAX_CHUNK_FRAMES, max(1, CHUNK_BYTES // max(frame_bytes, 1))))
