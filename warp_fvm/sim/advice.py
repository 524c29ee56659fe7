"""Warnings that help: setups that run but are probably not what the user meant."""

from __future__ import annotations

import logging

log = logging.getLogger("warp_fvm")


def scene_warnings(scene, dt_critical: float) -> list[str]:
    """Messages for a free body under gravity, an explicit dt above the critical step and a
    ``time.usd_fps`` that dt cannot give exactly. (A probe point outside the body is an input
    error, raised when the scene is parsed.)"""
    out, src = [], scene.source
    if not scene.fixed and scene.gravity is not None and any(scene.gravity):
        out.append(f"{src}: [gravity] with no [[fixed]] side: the free body just falls")
    if scene.integrator.explicit and scene.time.dt > dt_critical:
        out.append(f"{src}: time.dt = {scene.time.dt:g} exceeds the predicted critical step "
                   f"{dt_critical:.4g} s of {scene.integrator.method}: expect it to blow up")
    fps, asked = scene.time.frames_per_second, scene.time.usd_fps
    if asked is not None and abs(fps - asked) > 1e-9 * asked:
        out.append(f"{src}: time.usd_fps = {asked:g}: dt = {scene.time.dt:.6g} s gives no whole "
                   f"number of steps per frame; writing every {scene.time.output_every} steps, "
                   f"{fps:.6g} frames per simulated second (the stage plays at that rate)")
    return out
