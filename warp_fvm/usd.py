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
    """Time-sampled stage written in memory and saved (atomically) by ``save()``."""

    def __init__(self, path: str | Path, name: str, triangles: np.ndarray,
                 frames_per_second: float):
        from pxr import Sdf, Usd, UsdGeom, Vt

        self._Vt, self._Sdf = Vt, Sdf
        self.path = Path(path)
        self.fps = float(frames_per_second)
        self.stage = Usd.Stage.CreateInMemory()
        stage = self.stage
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
        self.mesh = UsdGeom.Mesh.Define(stage, f"/World/{prim_name}")
        self.mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(triangles)))
        self.mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(
            np.ascontiguousarray(triangles, dtype=np.int32).ravel()))
        self.mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        self.mesh.CreateDoubleSidedAttr(True)
        self._points = self.mesh.CreatePointsAttr()
        self._extent = self.mesh.CreateExtentAttr()
        self._velocities = self.mesh.CreateVelocitiesAttr()
        self._energy = UsdGeom.PrimvarsAPI(self.mesh).CreatePrimvar(
            "elasticEnergyDensity", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.uniform)
        self.frames = 0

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
        self.frames += 1

    def save(self) -> None:
        """Export beside the target, then rename: the stage appears whole or not at all."""
        tmp = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix}")
        self.stage.GetRootLayer().Export(str(tmp))
        os.replace(tmp, self.path)
