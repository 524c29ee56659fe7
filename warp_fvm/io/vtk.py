"""ParaView time series: ``DIR/vtk/frame_0000.vtu``, ... and the index ``DIR/<name>.pvd``.

Each VTU (VTK XML UnstructuredGrid, written here without meshio) holds the mesh in material
(rest) coordinates (a triangle mesh at z = 0, or tetrahedra) with

* point data ``displacement`` x − X [m] and ``velocity`` v [m/s], 3 components (z = 0 in 2D): in
  ParaView, *Warp By Vector* with ``displacement`` (scale 1) shows the deformed body;
* cell data ``energy_density`` Ψ [J/m² in 2D, J/m³ in 3D], ``stress`` (Cauchy σ [Pa], 9
  components xx, xy, xz, yx, …, zz, which ParaView reads as a tensor; in 2D σ_zz as in
  ``fields``), ``von_mises`` [Pa], ``det_f``.

All arrays are float64 (connectivity int64) in one ``AppendedData`` block, ``encoding="raw"``
with UInt64 size headers: a frame is a few memory copies, and the geometry's bytes (points,
connectivity, offsets, types) are built once per series and reused. ``compress="zlib"``
compresses each array in 32 KiB blocks (``vtkZLibDataCompressor``, level 1): files about
2–3× smaller, written several times slower.

The files are written by one background thread (``background=True``, the default) while the
simulation steps: the arrays of a frame are copied and queued (at most ``QUEUE_FRAMES`` frames
wait, so memory stays bounded), and the thread builds and writes the file, so that its I/O (and
the compression) overlaps the next steps on a second core. A write error is raised by the next
``add_frame``, ``save`` or ``close``.

The ``.pvd`` collection lists every frame with its time [s] (``timestep``); open it in ParaView to
play the run. Frame files are written beside and renamed into place; the index is rewritten by
``save()`` (which the runner calls every few seconds and at the end) once the queued files are
written, so it lists only whole files.
"""

from __future__ import annotations

import itertools
import queue
import threading
import xml.etree.ElementTree as ET
import zlib
from pathlib import Path

import numpy as np

from .safefile import atomic_write, check_regular, fsync_path, output_errors

FRAME_DIR = "vtk"
MAX_PVD_BYTES = 2**30  # an index read back by resume (10^7 frames)
QUEUE_FRAMES = 4  # frames waiting for the background writer at most
COMPRESSION = ("none", "zlib")
BLOCK = 1 << 15  # uncompressed bytes per zlib block, as VTK writes them
VTK_CELL = {3: 5, 4: 10}  # vertices per cell: VTK_TRIANGLE, VTK_TETRA
POINT_ARRAYS = ("displacement", "velocity")
CELL_ARRAYS = ("energy_density", "stress", "von_mises", "det_f")


def _lift(a: np.ndarray) -> np.ndarray:
    """[n, 2 or 3] → [n, 3] float64 (z = 0 for 2D points)."""
    out = np.zeros((len(a), 3))
    out[:, :a.shape[1]] = a
    return out


def _block(a: np.ndarray, compress: str) -> bytes | list:
    """An array's appended block: UInt64 byte count and the raw bytes, or the zlib header
    [blocks, block size, last block size, compressed sizes...] and the compressed blocks."""
    raw = memoryview(np.ascontiguousarray(a)).cast("B")
    if compress == "none":
        return [np.uint64(raw.nbytes).tobytes(), raw]
    parts = [zlib.compress(raw[i:i + BLOCK], 1) for i in range(0, max(raw.nbytes, 1), BLOCK)]
    last = raw.nbytes - (len(parts) - 1) * BLOCK
    header = np.array([len(parts), BLOCK, last, *map(len, parts)], dtype="<u8")
    return [header.tobytes(), *parts]


class _Background:
    """One worker thread running queued jobs in order; the first error is kept and raised by
    ``check`` (and so by ``submit``, ``wait`` and ``close``)."""

    def __init__(self, depth: int):
        self.jobs: queue.Queue = queue.Queue(depth)
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, name="warp_fvm-vtk", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while True:
            job = self.jobs.get()
            try:
                if job is None:
                    return
                if self.error is None:
                    job()
            except BaseException as exc:  # noqa: BLE001 (handed to the main thread)
                self.error = exc
            finally:
                self.jobs.task_done()

    def check(self) -> None:
        if self.error is not None:
            error, self.error = self.error, None
            raise error

    def submit(self, job) -> None:
        self.check()
        self.jobs.put(job)

    def wait(self) -> None:
        self.jobs.join()
        self.check()

    def close(self) -> None:
        if self.thread.is_alive():
            self.jobs.put(None)
            self.thread.join()
        self.check()


class VtkWriter:
    """Write the frames of one run; ``keep_until`` [s] continues an earlier series (resume),
    keeping its frames up to that time and deleting the later ones.

    rest: material positions X [n, 2] m and triangles [T, 3] (counter-clockwise), or X [n, 3]
    and tets [T, 4] (positive); compress: ``none`` (raw binary) or ``zlib``; background: write
    the files on a worker thread.
    """

    def __init__(self, out_dir: str | Path, name: str, rest: np.ndarray, cells: np.ndarray,
                 keep_until: float | None = None, compress: str = "none",
                 background: bool = True):
        if compress not in COMPRESSION:
            raise ValueError(f"compress must be one of {COMPRESSION}, not {compress!r}")
        self.rest = np.asarray(rest, dtype=np.float64)
        cells = np.asarray(cells, dtype="<i8")
        if cells.ndim != 2 or cells.shape[1] not in VTK_CELL or self.rest.shape[1:] != (
                cells.shape[1] - 1,):
            raise ValueError(f"cells must be triangles [T, 3] of 2D points or tets [T, 4] of 3D "
                             f"points, not {cells.shape} of {self.rest.shape}")
        self.out_dir, self.compress = Path(out_dir), compress
        self.path = self.out_dir / f"{name}.pvd"
        with output_errors(self.out_dir / FRAME_DIR):
            (self.out_dir / FRAME_DIR).mkdir(parents=True, exist_ok=True)
        self.n, (self.t, corners) = len(self.rest), cells.shape
        self._geometry = [_block(_lift(self.rest), compress), _block(cells.ravel(), compress),
                          _block(corners * np.arange(1, self.t + 1, dtype="<i8"), compress),
                          _block(np.full(self.t, VTK_CELL[corners], dtype="<u1"), compress)]
        self._header = None  # the XML before the appended data (fixed sizes: built once)
        self.entries: list[tuple[float, str]] = []  # (time [s], file relative to out_dir)
        self._whole: set[str] = set()  # the entries' files written whole (or kept at resume)
        self._saved = -1
        self._unsynced: list[Path] = []  # files written since the last durable save
        if keep_until is not None and self.path.exists():
            self._keep(keep_until)
        self._worker = _Background(QUEUE_FRAMES) if background else None

    def _keep(self, keep_until: float) -> None:
        """Continue the series of ``self.path``: keep its entries up to ``keep_until`` [s],
        delete every frame file after them (listed or not: a killed run may have written some
        after its last save), and check that the kept ones end at ``keep_until``."""
        from ..errors import SceneError

        check_regular(self.path, MAX_PVD_BYTES, what="ParaView index")
        try:
            listed = read_pvd(self.path)
        except (OSError, ET.ParseError, TypeError, ValueError) as exc:
            raise SceneError(f"cannot read the ParaView index to continue it ({exc})",
                             str(self.path)) from None
        for time, file in listed:
            if time <= keep_until * (1 + 1e-12) and file == _frame_file(len(self.entries)):
                self.entries.append((time, file))
                self._whole.add(file)
        if not self.entries or abs(self.entries[-1][0] - keep_until) > 1e-12 * abs(keep_until):
            last = self.entries[-1][0] if self.entries else None
            raise SceneError(f"the index lists frames up to t = {last} s, not up to the "
                             f"checkpoint's t = {keep_until!r} s: it cannot be continued whole",
                             str(self.path))
        for path in (self.out_dir / FRAME_DIR).glob("frame_*.vtu"):
            try:
                index = int(path.stem.split("_")[-1])
            except ValueError:
                continue
            if index >= len(self.entries):
                path.unlink(missing_ok=True)

    def _xml(self, blocks: list) -> bytes:
        """The VTKFile header for the data blocks ``blocks`` (offsets from their sizes)."""
        sizes = [sum(len(memoryview(p).cast("B")) for p in b) for b in blocks]
        offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int)
        names = [*POINT_ARRAYS, *CELL_ARRAYS, "points", "connectivity", "offsets", "types"]
        comps = {"displacement": 3, "velocity": 3, "stress": 9, "points": 3}
        types = {"connectivity": "Int64", "offsets": "Int64", "types": "UInt8"}

        def array(i: int) -> str:
            name = names[i]
            attrs = f'type="{types.get(name, "Float64")}"'
            attrs += "" if name == "points" else f' Name="{name}"'
            if name in comps:
                attrs += f' NumberOfComponents="{comps[name]}"'
            return f'<DataArray {attrs} format="appended" offset="{offsets[i]}"/>'

        compressor = ' compressor="vtkZLibDataCompressor"' if self.compress == "zlib" else ""
        lines = [
            '<?xml version="1.0"?>',
            f'<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" '
            f'header_type="UInt64"{compressor}>',
            "<UnstructuredGrid>",
            f'<Piece NumberOfPoints="{self.n}" NumberOfCells="{self.t}">',
            '<PointData Vectors="displacement">', array(0), array(1), "</PointData>",
            '<CellData Scalars="energy_density" Tensors="stress">',
            *[array(i) for i in range(2, 6)], "</CellData>",
            "<Points>", array(6), "</Points>",
            "<Cells>", array(7), array(8), array(9), "</Cells>",
            "</Piece>", "</UnstructuredGrid>",
            '<AppendedData encoding="raw">', "_"]
        return "\n".join(lines).encode()

    def add_frame(self, time: float, positions: np.ndarray, velocities: np.ndarray,
                  energy_density: np.ndarray, cauchy: np.ndarray, von_mises: np.ndarray,
                  det_f: np.ndarray, *, owned: bool = False) -> Path:
        """Queue (or write) the next frame file: positions, velocities [n, 2 or 3]; energy_density,
        von_mises, det_f [T]; cauchy [T, 3, 3]. Returns its path. The arrays are copied for the
        background writer unless ``owned`` (the caller never changes them afterwards)."""
        copy = ((lambda a: np.asarray(a, dtype="<f8")) if owned  # noqa: E731
                else (lambda a: np.array(a, dtype="<f8")))
        data = [_lift(copy(positions) - self.rest), _lift(copy(velocities)), copy(energy_density),
                copy(cauchy).reshape(-1, 9), copy(von_mises), copy(det_f)]
        file = _frame_file(len(self.entries))
        if self._worker is None:
            self._write(file, data)
        else:
            self._worker.submit(lambda: self._write(file, data))
        self.entries.append((float(time), file))
        return self.out_dir / file

    def _write(self, file: str, data: list) -> None:
        target = self.out_dir / file
        blocks = [_block(a, self.compress) for a in data] + self._geometry
        header = self._header if self.compress == "none" else None
        if header is None:
            header = self._xml(blocks)
            if self.compress == "none":
                self._header = header
        def write(out):
            out.write(header)
            for block in blocks:
                for part in block:
                    out.write(part)
            out.write(b"\n</AppendedData>\n</VTKFile>\n")

        atomic_write(target, write)
        self._unsynced.append(target)
        self._whole.add(file)

    def save(self, durable: bool = False) -> None:
        """(Re)write the ``.pvd`` index of the frames written so far, atomically (only when
        frames were added since the last save), after the queued files are written; it lists
        the entries up to the first whose file a write error left unwritten (that error is
        raised after the index is written).
        ``durable``: the frame files, the index and the folders flushed to the disk too."""
        error = None
        if self._worker is not None:
            try:
                self._worker.wait()
            except Exception as exc:  # noqa: BLE001 (raised below, once the index lists the rest)
                error = exc
        whole = list(itertools.takewhile(lambda e: e[1] in self._whole, self.entries))
        if self._saved != len(whole):
            root = ET.Element("VTKFile", type="Collection", version="0.1",
                              byte_order="LittleEndian")
            collection = ET.SubElement(root, "Collection")
            for time, file in whole:
                ET.SubElement(collection, "DataSet", timestep=repr(time), group="", part="0",
                              file=file)
            ET.indent(root)
            atomic_write(self.path, lambda f: ET.ElementTree(root).write(
                f, encoding="utf-8", xml_declaration=True), durable=durable)
            self._saved = len(whole)
        if error is not None:
            raise error
        if durable:
            for path in self._unsynced:
                fsync_path(path)
            self._unsynced.clear()
            fsync_path(self.out_dir / FRAME_DIR)
            fsync_path(self.out_dir)

    def close(self) -> None:
        try:
            self.save()
        finally:
            if self._worker is not None:
                self._worker.close()


def _frame_file(index: int) -> str:
    """The file of the frame ``index`` relative to the run folder."""
    return f"{FRAME_DIR}/frame_{index:04d}.vtu"


def read_pvd(path: str | Path) -> list[tuple[float, str]]:
    """(time [s], file) of each data set of a ``.pvd`` collection, in file order."""
    root = ET.parse(path).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]
