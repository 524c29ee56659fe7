"""The ParaView series as written by ``io/vtk.py``: raw and zlib VTUs hold the same arrays, read by
meshio and (where the ``vtk`` package is installed) by VTK's own XML reader, ParaView's."""

import importlib.util

import numpy as np
import pytest

from conftest import beam
from warp_fvm import OutputOptions, parse_scene, run_scene
from warp_fvm.io.vtk import read_pvd

ARRAYS = {"point": ("displacement", "velocity"),
          "cell": ("energy_density", "stress", "von_mises", "det_f")}


@pytest.fixture(scope="module")
def series(tmp_path_factory):
    scene = parse_scene(beam(gravity={"acceleration": [0.0, -9.81]},
                             time={"dt": 1e-3, "duration": 0.03, "output_every": 10}))
    out = {}
    for compress in ("none", "zlib"):
        folder = tmp_path_factory.mktemp(compress)
        run_scene(scene, "cpu", folder, outputs=OutputOptions(
            usd=False, plot=False, vtk=True, vtk_compress=compress))
        out[compress] = folder
    return out


def test_raw_and_zlib_hold_the_same_frames(series):
    import meshio

    raw, packed = series["none"], series["zlib"]
    assert read_pvd(raw / "beam.pvd") == read_pvd(packed / "beam.pvd")
    for _, file in read_pvd(raw / "beam.pvd"):
        a, b = meshio.read(raw / file), meshio.read(packed / file)
        np.testing.assert_array_equal(a.points, b.points)
        np.testing.assert_array_equal(a.cells[0].data, b.cells[0].data)
        for name in ARRAYS["point"]:
            np.testing.assert_array_equal(a.point_data[name], b.point_data[name])
        for name in ARRAYS["cell"]:
            np.testing.assert_array_equal(a.cell_data[name][0], b.cell_data[name][0])
        assert b"vtkZLibDataCompressor" in (packed / file).read_bytes()[:1000]
        assert b'encoding="raw"' in (raw / file).read_bytes()[:2000]


@pytest.mark.skipif(importlib.util.find_spec("vtk") is None, reason="needs the vtk package")
@pytest.mark.parametrize("compress", ["none", "zlib"])
def test_vtk_reads_the_frames(series, compress):
    import meshio
    import vtk
    from vtk.util.numpy_support import vtk_to_numpy

    folder = series[compress]
    for _, file in read_pvd(folder / "beam.pvd"):
        reader = vtk.vtkXMLUnstructuredGridReader()
        reader.SetFileName(str(folder / file))
        reader.Update()
        grid, ref = reader.GetOutput(), meshio.read(folder / file)
        assert grid.GetNumberOfCells() == len(ref.cells[0].data)
        assert {grid.GetCellType(i) for i in range(grid.GetNumberOfCells())} == {5}  # triangles
        np.testing.assert_array_equal(vtk_to_numpy(grid.GetPoints().GetData()), ref.points)
        np.testing.assert_array_equal(
            vtk_to_numpy(grid.GetCells().GetConnectivityArray()), ref.cells[0].data.ravel())
        for name in ARRAYS["point"]:
            np.testing.assert_array_equal(vtk_to_numpy(grid.GetPointData().GetArray(name)),
                                          ref.point_data[name])
        for name in ARRAYS["cell"]:
            np.testing.assert_array_equal(vtk_to_numpy(grid.GetCellData().GetArray(name)),
                                          ref.cell_data[name][0])
        assert grid.GetCellData().GetTensors().GetName() == "stress"
        assert grid.GetPointData().GetVectors().GetName() == "displacement"


@pytest.mark.parametrize("background", [True, False])
def test_after_a_write_error_the_index_lists_only_whole_files(tmp_path, monkeypatch, background):
    """Frame 1's file cannot be written: the error reaches the caller, and the index lists the
    frames before it, every one of them on disk, never a file that is missing."""
    from warp_fvm.errors import OutputError
    from warp_fvm.io import vtk

    real = vtk.atomic_write

    def failing(path, write, **kw):
        if path.name == "frame_0001.vtu":
            raise OutputError("disk full (test)", str(path))
        return real(path, write, **kw)

    monkeypatch.setattr(vtk, "atomic_write", failing)
    rest = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    writer = vtk.VtkWriter(tmp_path, "t", rest, [[0, 1, 2]], background=background)
    zeros = np.zeros(1)
    errors = 0
    for k in range(4):
        try:
            writer.add_frame(0.1 * k, rest, rest, zeros, np.zeros((1, 3, 3)), zeros, zeros + 1)
        except OutputError:
            errors += 1
    try:
        writer.close()
    except OutputError:
        errors += 1
    assert errors >= 1
    listed = read_pvd(tmp_path / "t.pvd")
    assert [f for _, f in listed] == ["vtk/frame_0000.vtu"]
    assert all((tmp_path / f).exists() for _, f in listed)


@pytest.mark.parametrize("rest, cells", [
    (np.zeros((3, 2)), [[0, 1, 2, 0]]),     # tets of 2D points
    (np.zeros((4, 3)), [[0, 1, 2]]),        # triangles of 3D points
    (np.zeros((3, 2)), [[0, 1, 2, 0, 1]]),  # five corners
    (np.zeros((3, 2)), [0, 1, 2])])         # not a table
def test_cells_that_fit_no_vtk_cell_type_are_refused_before_any_file(tmp_path, rest, cells):
    from warp_fvm.io.vtk import VtkWriter

    with pytest.raises(ValueError, match="cells must be"):
        VtkWriter(tmp_path / "o", "t", rest, cells)
    assert not (tmp_path / "o").exists()
