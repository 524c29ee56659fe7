"""Failure detection at output frames: a non-finite state, an inverted triangle, energy growth.

``FailureDetector`` keeps, per variant, the total energy at the first checked frame and the
largest kinetic + elastic energy so far; an unstable explicit step feeds spurious energy into
the motion, so total − total(first) > ``energy_growth`` × max(kinetic + elastic) is a failure.
Inverted triangles (det F ≤ 0) fail unless the material survives inversion
(``Material.survives_inversion``). The reference is part of a checkpoint (``state()``).
"""

from __future__ import annotations

import numpy as np

from ..errors import SimulationFailure


class FailureDetector:
    """Checks the frames of one variant of a simulation."""

    def __init__(self, energy_growth: float, survives_inversion: bool):
        self.energy_growth = float(energy_growth)
        self.survives_inversion = survives_inversion
        self.reference: list[float] | None = None  # [total at the first frame, max K + U]

    def state(self) -> np.ndarray:
        """The detector's memory as an array (NaN when nothing was checked yet)."""
        return np.array(self.reference if self.reference is not None else [np.nan, np.nan])

    def restore(self, values: np.ndarray) -> None:
        values = np.asarray(values, dtype=np.float64)
        self.reference = None if np.isnan(values).any() else [float(v) for v in values]

    def check(self, frame, sim, variant: int = 0) -> None:
        """Raise ``SimulationFailure`` if ``frame`` (of ``variant`` of ``sim``) shows a failure."""
        values = np.array(frame.row(), dtype=np.float64)
        if not np.isfinite(values).all():
            x, v = sim.positions(variant), sim.velocities(variant)
            bad = np.flatnonzero(~(np.isfinite(x).all(axis=1) & np.isfinite(v).all(axis=1)))
            where = f"vertex {bad[0]} has x = {x[bad[0]].tolist()}, v = {v[bad[0]].tolist()}" \
                if bad.size else "energies are not finite"
            raise SimulationFailure(f"non-finite state: {where}", frame.step, frame.time)
        mechanical = frame.kinetic + frame.elastic
        if self.reference is None:
            self.reference = [frame.total, mechanical]
        self.reference[1] = max(self.reference[1], mechanical)
        growth = frame.total - self.reference[0]
        bound = self.energy_growth * self.reference[1]
        if self.reference[1] > 0 and growth > bound:
            raise SimulationFailure(
                f"energy growth: total energy rose by {growth:.4g} J, more than "
                f"{self.energy_growth:g} x the largest kinetic + elastic energy "
                f"{self.reference[1]:.4g} J (unstable time step? predicted critical step "
                f"{sim.critical_dt():.4g} s, dt = {sim.dt:.4g} s)",
                frame.step, frame.time)
        if frame.min_det_f <= 0.0 and not self.survives_inversion:
            det = sim.det_f(variant)
            e = int(np.argmin(det))
            tri = sim.model.meshes[variant].triangles[e].tolist()
            raise SimulationFailure(f"triangle {e} {tri} inverted: det F = {det[e]:.4g} <= 0",
                                    frame.step, frame.time)
