"""ParaView time series: ``DIR/vtk/frame_0000.vtu``, ... (via meshio) and the index ``DIR/<name>.pvd``.

Each VTU holds the mesh in material (rest) coordinates, z = 0, with

* point data ``displacement`` x − X [m] and ``velocity`` v [m/s], 3 components (z = 0): in
  ParaView, *Warp By Vector* with ``displacement`` (scale 1) shows the deformed body;
* cell data ``energy_density`` Ψ [J/m²], ``stress`` (Cauchy σ [Pa], 9 components xx, xy, xz, yx,
  …, zz, which ParaView reads as a tensor; σ_zz as in ``fields``), ``von_mises`` [Pa], ``det_f``.

The ``.pvd`` collection lists every frame with its time [s] (``timestep``); open it in ParaView to
play the run. Frame files are written beside and renamed into place; the index is rewritten by
``save()`` (which the runner calls every few seconds and at the end), so it lists only whole files.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

FRAME_DIR = "vtk"


def _lift(a: np.ndarray) -> np.ndarray:
    """[n, 2] → [n, 3] with z = 0."""
    return np.column_stack([a, np.zeros(len(a))])


class VtkWriter:
    """Write the frames of one run; ``keep_until`` [s] continues an earlier series (resume),
    keeping its frames up to that time and deleting the later ones.

    rest: material positions X [n, 2] m; triangles [T, 3] (counter-clockwise).
    """

    def __init__(self, out_dir: str | Path, name: str, rest: np.ndarray, triangles: np.ndarray,
                 keep_until: float | None = None):
        self.out_dir = Path(out_dir)
        self.path = self.out_dir / f"{name}.pvd"
        (self.out_dir / FRAME_DIR).mkdir(parents=True, exist_ok=True)
        self.rest = np.asarray(rest, dtype=np.float64)
        self.triangles = np.asarray(triangles, dtype=np.int64)
        self.entries: list[tuple[float, str]] = []  # (time [s], file relative to out_dir)
        if keep_until is not None and self.path.exists():
            for time, file in read_pvd(self.path):
                if time <= keep_until * (1 + 1e-12):
                    self.entries.append((time, file))
                else:
                    (self.out_dir / file).unlink(missing_ok=True)

    def add_frame(self, time: float, positions: np.ndarray, velocities: np.ndarray,
                  energy_density: np.ndarray, cauchy: np.ndarray, von_mises: np.ndarray,
                  det_f: np.ndarray) -> Path:
        """Write the next frame file: positions, velocities [n, 2]; energy_density, von_mises,
        det_f [T]; cauchy [T, 3, 3]. Returns its path."""
        import meshio

        file = f"{FRAME_DIR}/frame_{len(self.entries):04d}.vtu"
        cells = {"energy_density": energy_density, "stress": np.reshape(cauchy, (-1, 9)),
                 "von_mises": von_mises, "det_f": det_f}
        mesh = meshio.Mesh(
            _lift(self.rest), [("triangle", self.triangles)],
            point_data={"displacement": _lift(np.asarray(positions) - self.rest),
                        "velocity": _lift(np.asarray(velocities))},
            cell_data={k: [np.asarray(v, dtype=np.float64)] for k, v in cells.items()})
        target = self.out_dir / file
        tmp = target.with_name(f".{target.name}.partial")
        mesh.write(tmp, file_format="vtu")
        os.replace(tmp, target)
        self.entries.append((float(time), file))
        return target

    def save(self) -> None:
        """(Re)write the ``.pvd`` index of the frames written so far, atomically."""
        root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
        collection = ET.SubElement(root, "Collection")
        for time, file in self.entries:
            ET.SubElement(collection, "DataSet", timestep=repr(time), group="", part="0",
                          file=file)
        ET.indent(root)
        tmp = self.path.with_name(f".{self.path.name}.partial")
        ET.ElementTree(root).write(tmp, encoding="utf-8", xml_declaration=True)
        os.replace(tmp, self.path)

    def close(self) -> None:
        self.save()


def read_pvd(path: str | Path) -> list[tuple[float, str]]:
    """(time [s], file) of each data set of a ``.pvd`` collection, in file order."""
    root = ET.parse(path).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]
