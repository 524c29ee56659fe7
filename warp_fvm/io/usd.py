"""USD animation of the deformed mesh (``pxr`` is imported only when a writer is made).

The stage holds one ``UsdGeom.Mesh`` at ``/World/<name>``: topology at the default time; points,
extent, velocities and the per-face primvar ``elasticEnergyDensity`` [J/m²] sampled at each
output frame. Time code = simulated time × frames per simulated second, and
timeCodesPerSecond = framesPerSecond = output frames per simulated second, so the stage plays at
real speed (time code k = output frame k when the run length is a multiple of ``output_every``).
upAxis is Y, metersPerUnit 1.

Flat (``thickness = 0``, the default): the mesh's own triangles and vertices, z = 0,
``doubleSided``. A slab (``thickness = T > 0``, for renderers): 2n points, the bottom layer
(vertex i, z = −T/2) then the top layer (vertex n + i, z = +T/2); faces in the order top
triangles [T faces, as in the mesh], bottom triangles (reversed), then one quad per boundary
edge (the side walls); every face is wound counter-clockwise seen from outside (right-handed
orientation: the normals point out of the closed slab), so ``doubleSided`` is off. Per-face
primvars hold one value per face, the wall of a boundary edge taking the value of its triangle.

``color_field`` (``energy``, ``von_mises`` or ``det_f``, see ``fields.FIELDS``) adds the
``displayColor`` primvar (per face, viridis, converted to linear RGB) over the field's range
across all frames (recoloured on ``close()``; while running, over the range so far). The field is
also stored as a per-face primvar: ``elasticEnergyDensity`` [J/m²], ``vonMisesStress`` [Pa],
``detF`` [-].
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

COLOR_PRIMVARS = {"energy": "elasticEnergyDensity", "von_mises": "vonMisesStress",
                  "det_f": "detF"}
_VIRIDIS = np.array([(0.267, 0.005, 0.329), (0.279, 0.175, 0.483), (0.230, 0.322, 0.546),
                     (0.173, 0.449, 0.558), (0.128, 0.567, 0.551), (0.158, 0.684, 0.502),
                     (0.369, 0.789, 0.383), (0.678, 0.864, 0.190), (0.993, 0.906, 0.144)])
_CUSTOM = "warp_fvm"  # customData key on the mesh prim: how the stage was laid out


def colormap(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Viridis colours of values [k] over [lo, hi], as linear RGB in [0, 1], shape [k, 3]."""
    s = np.clip((np.asarray(values, dtype=np.float64) - lo) / ((hi - lo) or 1.0), 0.0, 1.0)
    knots = np.linspace(0.0, 1.0, len(_VIRIDIS))
    srgb = np.column_stack([np.interp(s, knots, _VIRIDIS[:, c]) for c in range(3)])
    return np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)


class Layout:
    """Points and faces of the stage for a mesh of ``triangles`` [T, 3] (every vertex used).

    face_counts [faces], face_indices [Σ counts], face_triangle [faces]: the mesh triangle that
    gives each face its per-face values.
    """

    def __init__(self, triangles: np.ndarray, thickness: float = 0.0):
        tri = np.asarray(triangles, dtype=np.int64)
        self.vertex_count, self.thickness = int(tri.max()) + 1, float(thickness)
        n, ids = self.vertex_count, np.arange(len(tri))
        if self.thickness <= 0.0:
            self.face_counts, self.face_indices, self.face_triangle = \
                np.full(len(tri), 3), tri.ravel(), ids
            return
        edges = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
        owner = np.tile(ids, 3)
        _, inverse, counts = np.unique(np.sort(edges, axis=1), axis=0, return_inverse=True,
                                       return_counts=True)
        boundary = counts[inverse.ravel()] == 1  # oriented as in its (counter-clockwise) triangle
        a, b = edges[boundary, 0], edges[boundary, 1]
        walls = np.column_stack([a, b, b + n, a + n])  # normal (b − a) × z: outward
        self.face_counts = np.concatenate([np.full(2 * len(tri), 3), np.full(len(a), 4)])
        self.face_indices = np.concatenate([(tri + n).ravel(), tri[:, ::-1].ravel(),
                                            walls.ravel()])
        self.face_triangle = np.concatenate([ids, ids, owner[boundary]])

    def points(self, xy: np.ndarray) -> np.ndarray:
        """Stage points [n or 2n, 3] of positions xy [n, 2]."""
        if self.thickness <= 0.0:
            return np.column_stack([xy, np.zeros(len(xy))])
        h = np.full(len(xy), 0.5 * self.thickness)
        return np.concatenate([np.column_stack([xy, -h]), np.column_stack([xy, h])])

    def vectors(self, v: np.ndarray) -> np.ndarray:
        """Per-point vectors [n or 2n, 3] (z = 0) of per-vertex v [n, 2]."""
        lifted = np.column_stack([v, np.zeros(len(v))])
        return lifted if self.thickness <= 0.0 else np.concatenate([lifted, lifted])


class UsdWriter:
    """Time-sampled stage held in memory and saved (atomically) by ``save()``.

    ``save()`` may be called at any time (the runner calls it every few seconds), so that the file
    on disk always holds the frames written so far; ``close()`` finishes the colours and saves.
    """

    def __init__(self, path: str | Path, name: str, triangles: np.ndarray,
                 frames_per_second: float, thickness: float = 0.0,
                 color_field: str | None = None):
        from pxr import Sdf, Usd, UsdGeom, Vt

        self.path = Path(path)
        self.fps = float(frames_per_second)
        layout = Layout(triangles, thickness)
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
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(
            layout.face_counts.astype(np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(
            np.ascontiguousarray(layout.face_indices, dtype=np.int32)))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateDoubleSidedAttr(layout.thickness <= 0.0)
        mesh.CreatePointsAttr()
        mesh.CreateExtentAttr()
        mesh.CreateVelocitiesAttr()
        primvars = UsdGeom.PrimvarsAPI(mesh)
        for field in ["energy"] + ([color_field] if color_field not in (None, "energy") else []):
            primvars.CreatePrimvar(COLOR_PRIMVARS[field], Sdf.ValueTypeNames.FloatArray,
                                   UsdGeom.Tokens.uniform)
        if color_field is not None:
            mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.uniform)
        mesh.GetPrim().SetCustomDataByKey(_CUSTOM, {
            "thickness": layout.thickness, "colorField": color_field or "",
            "vertexCount": layout.vertex_count, "triangleCount": len(triangles)})
        self._bind(stage, mesh, layout, color_field)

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
        mesh = UsdGeom.Mesh(stage.GetDefaultPrim().GetChildren()[0])
        info = dict(mesh.GetPrim().GetCustomDataByKey(_CUSTOM) or {})
        thickness, n = float(info.get("thickness", 0.0)), int(info.get("vertexCount", 0))
        indices = np.array(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
        count = int(info.get("triangleCount", len(indices) // 3))
        triangles = indices[: 3 * count].reshape(-1, 3) - (n if thickness > 0 else 0)
        self._bind(stage, mesh, Layout(triangles, thickness), info.get("colorField") or None)
        last = keep_until * self.fps
        for attr in self._sampled():
            for tc in attr.GetTimeSamples():
                if tc > last * (1 + 1e-12):
                    attr.ClearAtTime(tc)
        stage.SetEndTimeCode(last)
        return self

    def _bind(self, stage, mesh, layout: Layout, color_field: str | None) -> None:
        from pxr import UsdGeom, Vt

        self._Vt = Vt
        self.stage, self.mesh, self.layout, self.color_field = stage, mesh, layout, color_field
        self._points = mesh.GetPointsAttr()
        self._extent = mesh.GetExtentAttr()
        self._velocities = mesh.GetVelocitiesAttr()
        primvars = UsdGeom.PrimvarsAPI(mesh)
        self._energy = primvars.GetPrimvar("elasticEnergyDensity")
        self._source = self._color = None
        if color_field is not None:
            self._source = primvars.GetPrimvar(COLOR_PRIMVARS[color_field])
            self._color = mesh.GetDisplayColorPrimvar()
        self._range = [np.inf, -np.inf]

    def _sampled(self):
        attrs = [self._points, self._extent, self._velocities, self._energy.GetAttr()]
        if self.color_field is not None:
            attrs += [self._source.GetAttr(), self._color.GetAttr()]
        return list({a.GetName(): a for a in attrs}.values())

    def time_code(self, time: float) -> float:
        return time * self.fps

    def add_frame(self, time: float, positions: np.ndarray, velocities: np.ndarray,
                  energy_density: np.ndarray, color_values: np.ndarray | None = None) -> None:
        """One frame at ``time`` [s]: positions [n, 2] m, velocities [n, 2] m/s, energy density
        [T] J/m², and the ``color_field`` values [T] (needed unless it is ``energy``)."""
        Vt, lay = self._Vt, self.layout
        tc = self.time_code(time)
        p = lay.points(positions).astype(np.float32)
        self._points.Set(Vt.Vec3fArray.FromNumpy(p), tc)
        self._extent.Set(Vt.Vec3fArray.FromNumpy(np.stack([p.min(axis=0), p.max(axis=0)])), tc)
        self._velocities.Set(Vt.Vec3fArray.FromNumpy(lay.vectors(velocities).astype(np.float32)),
                             tc)
        per_face = np.asarray(energy_density)[lay.face_triangle].astype(np.float32)
        self._energy.Set(Vt.FloatArray.FromNumpy(per_face), tc)
        if self.color_field is not None:
            if self.color_field != "energy":
                per_face = np.asarray(color_values)[lay.face_triangle].astype(np.float32)
                self._source.Set(Vt.FloatArray.FromNumpy(per_face), tc)
            self._range = [min(self._range[0], float(per_face.min())),
                           max(self._range[1], float(per_face.max()))]
            self._set_color(per_face, tc)
        self.stage.SetEndTimeCode(max(self.stage.GetEndTimeCode(), tc))

    def _set_color(self, per_face: np.ndarray, tc: float) -> None:
        rgb = colormap(per_face, *self._range).astype(np.float32)
        self._color.Set(self._Vt.Vec3fArray.FromNumpy(rgb), tc)

    def recolor(self) -> None:
        """Colour every frame over the field's range across all frames."""
        if self.color_field is None:
            return
        attr = self._source.GetAttr()
        samples = {tc: np.array(attr.Get(tc)) for tc in attr.GetTimeSamples()}
        if not samples:
            return
        self._range = [min(float(v.min()) for v in samples.values()),
                       max(float(v.max()) for v in samples.values())]
        for tc, values in samples.items():
            self._set_color(values, tc)

    def save(self) -> None:
        """Export beside the target, then rename: the stage appears whole or not at all."""
        tmp = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix}")
        self.stage.GetRootLayer().Export(str(tmp))
        os.replace(tmp, self.path)

    def close(self) -> None:
        self.recolor()
        self.save()


def check_compliance(path: str | Path) -> tuple[str, list[str], list[str]]:
    """Run USD's own checker on a stage file: (checker, rules checked, problems found).

    ``UsdUtils.ComplianceChecker`` (the engine of ``usdchecker``, base rules) where this OpenUSD
    has it; from OpenUSD 26 it is gone and its rules live in the validation framework, so then
    every registered ``UsdValidation`` validator runs instead. Problems are errors and failed
    checks (ComplianceChecker), or errors and warnings (UsdValidation), one string each.
    """
    from pxr import Usd, UsdUtils

    if hasattr(UsdUtils, "ComplianceChecker"):
        checker = UsdUtils.ComplianceChecker()
        checker.CheckCompliance(str(path))
        rules = [type(rule).__name__ for rule in checker._rules]
        return ("UsdUtils.ComplianceChecker", rules,
                list(checker.GetErrors()) + list(checker.GetFailedChecks()))
    from pxr import UsdValidation

    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    rules = sorted(v.GetMetadata().name for v in validators)
    errors = UsdValidation.ValidationContext(validators).Validate(Usd.Stage.Open(str(path)))
    bad = (UsdValidation.ValidationErrorType.Error, UsdValidation.ValidationErrorType.Warn)
    return ("UsdValidation", rules,
            [e.GetErrorAsString() for e in errors if e.GetType() in bad])
