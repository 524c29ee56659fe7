"""USD animation of the deformed mesh (``pxr`` is imported only when a writer is made).

The stage holds one ``UsdGeom.Mesh`` at ``/World/<name>``: topology at the default time; points
(z = 0), extent, velocities and the per-face primvar ``elasticEnergyDensity`` [J/m²] sampled at
each output frame. Time code = simulated time × frames per simulated second, and
timeCodesPerSecond = framesPerSecond = output frames per simulated second, so the stage plays at
real speed. upAxis is Y, metersPerUnit 1.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np


def _lift(xy: np.ndarray) -> np.ndarray:
    """[n, 2] → [n, 3] with z = 0."""
    return np.column_stack([xy, np.zeros(len(xy))])


class UsdWriter:
    """Time-sampled stage held in memory and saved (atomically) by ``save()``.

    ``save()`` may be called at any time (the runner calls it every few seconds), so that the file
    on disk always holds the frames written so far.
    """

    def __init__(self, path: str | Path, name: str, triangles: np.ndarray,
                 frames_per_second: float):
        from pxr import Sdf, Usd, UsdGeom, Vt

        self.path = Path(path)
        self.fps = float(frames_per_second)
        stage = Usd.Stage.CreateInMemory()
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        stage.SetTimeCodesPerSecond(self.fps)
        stage.SetFramesPerSecond(self.fps)
        stage.SetStartTimeCode(0.0)
        stage.SetEndTimeCode(0.0)
        world = UsdGeom.Xform.Define(stage, "/World")
        stage.SetDefaultPrim(world.GetPrim())
        prim_name = re.sub(r"[^A-Za-z0-9_]", "_", name)
        if not prim_name or prim_name[0].isdigit():
            prim_name = "_" + prim_name
        mesh = UsdGeom.Mesh.Define(stage, f"/World/{prim_name}")
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(triangles)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(
            np.ascontiguousarray(triangles, dtype=np.int32).ravel()))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateDoubleSidedAttr(True)
        mesh.CreatePointsAttr()
        mesh.CreateExtentAttr()
        mesh.CreateVelocitiesAttr()
        UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
            "elasticEnergyDensity", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.uniform)
        self._bind(stage, mesh)

    @classmethod
    def reopen(cls, path: str | Path, keep_until: float) -> "UsdWriter":
        """Open a stage written earlier, dropping the frames after time ``keep_until`` [s]."""
        from pxr import Usd, UsdGeom

        self = cls.__new__(cls)
        self.path = Path(path)
        disk = Usd.Stage.Open(str(self.path))
        stage = Usd.Stage.CreateInMemory()
        stage.GetRootLayer().TransferContent(disk.GetRootLayer())
        self.fps = stage.GetTimeCodesPerSecond()
        prim = stage.GetDefaultPrim().GetChildren()[0]
        self._bind(stage, UsdGeom.Mesh(prim))
        last = keep_until * self.fps
        for attr in self._sampled():
            for tc in attr.GetTimeSamples():
                if tc > last * (1 + 1e-12):
                    attr.ClearAtTime(tc)
        stage.SetEndTimeCode(last)
        return self

    def _bind(self, stage, mesh) -> None:
        from pxr import UsdGeom, Vt

        self._Vt = Vt
        self.stage, self.mesh = stage, mesh
        self._points = mesh.GetPointsAttr()
        self._extent = mesh.GetExtentAttr()
        self._velocities = mesh.GetVelocitiesAttr()
        self._energy = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("elasticEnergyDensity")

    def _sampled(self):
        return (self._points, self._extent, self._velocities, self._energy.GetAttr())

    def time_code(self, time: float) -> float:
        return time * self.fps

    def add_frame(self, time: float, positions: np.ndarray, velocities: np.ndarray,
                  energy_density: np.ndarray) -> None:
        Vt = self._Vt
        tc = self.time_code(time)
        p = _lift(positions).astype(np.float32)
        self._points.Set(Vt.Vec3fArray.FromNumpy(p), tc)
        self._extent.Set(Vt.Vec3fArray.FromNumpy(np.stack([p.min(axis=0), p.max(axis=0)])), tc)
        self._velocities.Set(Vt.Vec3fArray.FromNumpy(_lift(velocities).astype(np.float32)), tc)
        self._energy.Set(Vt.FloatArray.FromNumpy(energy_density.astype(np.float32)), tc)
        self.stage.SetEndTimeCode(max(self.stage.GetEndTimeCode(), tc))

    def save(self) -> None:
        """Export beside the target, then rename: the stage appears whole or not at all."""
        tmp = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix}")
        self.stage.GetRootLayer().Export(str(tmp))
        os.replace(tmp, self.path)
