"""Failure detection at output frames, in the user's terms.

Checked per variant at each output frame:

* **Non-finite state** (NaN or inf in x, v or an energy): a failure.
* **Spurious energy.** The exact dynamics conserves total = K + U + G − W (damping only lowers
  it). The excess e = total − total(first frame) is compared with the *physical* energy of the
  motion, S = max over frames of max(K + U − max(e, 0), |G|, |W|) (the excess is taken out of
  K + U, so spurious energy does not raise its own bar), and with what round-off can explain,
  R(n) = 10 (U(X̃) + n h) after n steps (``core/roundoff.py``: the rest-shape energy in the
  model's precision and the expected heat of one step's position rounding, which grows
  linearly, unlike an instability). The check fails when e > ``energy_growth`` × S + R(n).
  A body released from rest under gravity has K ≈ |G| growing like t²: S grows with it.
  The message says whether the excess grew exponentially over the last frames (an unstable time
  step) or drifted (a step too close to the limit of the deformed state, or round-off), and
  which setting to change.
* **Inverted triangles** (det F ≤ 0): a failure, unless the material survives inversion
  (``Material.survives_inversion``); then the first inversion is reported as a warning, and a
  mesh still inverted at the end of the run is a failure (``finish``).
* **Unconverged implicit steps**: a failure naming the residual and the settings.

The detector's memory is part of a checkpoint (``state()`` / ``restore()``), so a resumed run
judges against the same reference as the uninterrupted one.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from ..errors import SimulationFailure

log = logging.getLogger("warp_fvm")

HISTORY = 4  # frames of excess energy kept to tell exponential growth from drift


class FailureDetector:
    """Checks the frames of one variant of a simulation (see the module docstring).

    energy_growth: fraction of the physical energy the excess may reach; survives_inversion:
    the material law stays finite through det F ≤ 0; round_off: the model's ``RoundOff``.
    """

    def __init__(self, energy_growth: float, survives_inversion: bool, round_off=None):
        self.energy_growth = float(energy_growth)
        self.survives_inversion = survives_inversion
        self.round_off = round_off
        self.reference = None  # [first step, total at the first frame, physical scale S]
        self.history: list[tuple[int, float]] = []  # (step, excess) of recent frames
        self.warned_inversion = False

    # -- checkpoint ----------------------------------------------------------------------------
    def state(self) -> np.ndarray:
        """The detector's memory as a float64 array (NaN when nothing was checked yet)."""
        ref = self.reference if self.reference is not None else [np.nan] * 3
        hist = list(self.history) + [(np.nan, np.nan)] * (HISTORY - len(self.history))
        return np.array([*ref, float(self.warned_inversion)] +
                        [v for pair in hist for v in pair], dtype=np.float64)

    def restore(self, values: np.ndarray) -> None:
        v = np.asarray(values, dtype=np.float64)
        self.reference = None if np.isnan(v[:3]).any() else [int(v[0]), float(v[1]), float(v[2])]
        self.warned_inversion = bool(v[3] > 0) if v.size > 3 else False
        pairs = v[4:].reshape(-1, 2) if v.size > 4 else np.zeros((0, 2))
        self.history = [(int(s), float(e)) for s, e in pairs if not np.isnan(s)]

    # -- checks --------------------------------------------------------------------------------
    def check(self, frame, sim, variant: int = 0) -> None:
        """Raise ``SimulationFailure`` if ``frame`` (of ``variant`` of ``sim``) shows a failure."""
        values = np.array(frame.row(), dtype=np.float64)
        if not np.isfinite(values).all():
            x, v = sim.positions(variant), sim.velocities(variant)
            bad = np.flatnonzero(~(np.isfinite(x).all(axis=1) & np.isfinite(v).all(axis=1)))
            where = f"vertex {bad[0]} has x = {x[bad[0]].tolist()}, v = {v[bad[0]].tolist()}" \
                if bad.size else "energies are not finite"
            raise SimulationFailure(f"non-finite state: {where}{self._hint(sim, None)}",
                                    frame.step, frame.time)
        self.history = self.history[-HISTORY:]
        self._unconverged(frame, sim)
        self._energy(frame, sim, variant)
        self._inversion(frame, sim, variant)

    def _energy(self, frame, sim, variant: int) -> None:
        if self.reference is None:
            self.reference = [frame.step, frame.total, 0.0]
        first, total0, scale = self.reference
        excess = frame.total - total0
        physical = max(frame.kinetic + frame.elastic - max(excess, 0.0), abs(frame.gravity),
                       abs(frame.external_work))
        scale = self.reference[2] = max(scale, physical)
        self.history = (self.history + [(frame.step, excess)])[-HISTORY:]
        floor = (self.round_off.floor(variant, frame.step - first)
                 if self.round_off is not None else 0.0)
        if excess > self.energy_growth * scale + floor and excess > 0.0:
            share = excess / scale if scale > 0 else math.inf
            raise SimulationFailure(
                f"energy growth: the total energy rose by {excess:.4g} J ({share:.3g} x the "
                f"physical energy of the motion {scale:.4g} J; allowed "
                f"integrator.energy_growth = {self.energy_growth:g}){self._hint(sim, True)}",
                frame.step, frame.time)

    def exponential(self) -> bool:
        """Whether the excess energy grew exponentially: by a steady factor > 1.5 over the
        recent frames, or from below the allowed growth to over 10 × the physical energy
        within one frame (a drift crosses the bar gradually)."""
        e = [x for _, x in self.history]
        scale = self.reference[2] if self.reference is not None else 0.0
        if e and scale > 0 and e[-1] > 10.0 * scale:
            return True
        if len(e) < 3 or min(e) <= 0.0:
            return False
        ratios = [b / a for a, b in zip(e, e[1:])]
        return min(ratios) > 1.5

    def _hint(self, sim, energy: bool | None) -> str:
        """What happened and which setting to change: an unstable step (the excess grew
        exponentially, or dt is above the predicted limit), an overflow or collapse (a
        non-finite state without either), or a drift."""
        dt, crit = sim.dt, sim.critical_dt()
        where = f"dt = {dt:.4g} s, predicted critical step {crit:.4g} s"
        if not sim.solver.explicit:
            return f" (implicit {sim.solver.name}, {where})"
        if self.exponential() or dt > crit:
            return (f"; it grew exponentially: the time step is unstable ({where}); lower "
                    f"time.dt or use time.dt = \"auto\"")
        if energy is None:
            return (f"; the state overflowed or a triangle collapsed (det F -> 0) between two "
                    f"output frames ({where}); a smaller time.output_every shows how")
        precision = sim.model.precision.name
        advice = ("; or precision = \"mixed\" if float32 round-off heats the body"
                  if precision == "float32" else "")
        return (f"; it drifted rather than exploded: the step is close to the limit of the "
                f"deformed state ({where}; StVK stiffens under compression): lower time.dt or "
                f"integrator.safety{advice}")

    def _unconverged(self, frame, sim) -> None:
        stats = sim.solver.stats
        if stats is not None and getattr(stats, "unconverged", 0):
            o = sim.solver.options
            raise SimulationFailure(
                f"implicit solve did not converge: {stats.unconverged} step(s) ended with a "
                f"relative Newton residual up to {stats.worst_residual:.3g}, over 10 x the "
                f"tolerance {o.tolerance:g} (integrator.max_newton = {o.max_newton}, max_linear = "
                f"{o.max_linear}): raise them or lower time.dt", frame.step, frame.time)

    def _inversion(self, frame, sim, variant: int) -> None:
        if frame.min_det_f > 0.0:
            return
        det = sim.det_f(variant)
        e = int(np.argmin(det))
        tri = sim.model.meshes[variant].triangles[e].tolist()
        if not self.survives_inversion:
            raise SimulationFailure(f"triangle {e} {tri} inverted: det F = {det[e]:.4g} <= 0",
                                    frame.step, frame.time)
        if not self.warned_inversion:
            self.warned_inversion = True
            log.warning("%s: step %d, t = %.6g s: %d triangle(s) inverted (det F = %.4g at "
                        "triangle %d %s); %s keeps running, but a mesh still inverted at the "
                        "end fails", sim.name, frame.step, frame.time, int((det <= 0).sum()),
                        det[e], e, tri, sim.model.law.__name__)

    def finish(self, frame, sim, variant: int = 0) -> None:
        """At the end of a run: a mesh still inverted is a failure even for laws that
        survive inversion (the body has folded through itself)."""
        if frame.min_det_f <= 0.0:
            det = sim.det_f(variant)
            raise SimulationFailure(
                f"{int((det <= 0).sum())} triangle(s) still inverted at the end of the run "
                f"(min det F = {det.min():.4g}): the mesh folded through itself; the result is "
                f"not physical (a stiffer material, a smaller load or a finer mesh)",
                frame.step, frame.time)
