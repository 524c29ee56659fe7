"""Warnings that help: setups that run but are probably not what the user meant."""

from __future__ import annotations

import logging

import numpy as np

log = logging.getLogger("warp_fvm")


def scene_warnings(scene, dt_critical: float) -> list[str]:
    """Messages for a free body under gravity, an explicit dt above the critical step, a
    ``time.usd_fps`` that dt cannot give exactly, and a probe point far from every vertex."""
    from ..core.probes import nearest_vertex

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
    X, T = scene.mesh.vertices, scene.mesh.triangles
    edge = np.linalg.norm(X[T[:, 1]] - X[T[:, 0]], axis=1).max()
    probe = nearest_vertex(scene.mesh, scene.probe)
    gap = float(np.linalg.norm(X[probe] - np.asarray(scene.probe)))
    if gap > edge:
        out.append(f"{src}: probe.point = {list(scene.probe)} is {gap:.3g} m from the nearest "
                   f"vertex {probe} (longer than any edge): is it outside the body?")
    return out
