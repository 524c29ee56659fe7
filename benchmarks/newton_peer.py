"""NVIDIA Newton as a speed peer: ``SolverSemiImplicit`` on our triangle mesh, elasticity only.

Needs ``newton`` (written against 1.8.0): our vertices (z = 0) and triangles, particle masses
ρ A_i [kg] (the fixed side massless and inactive), gravity, k_mu = μ and k_lambda = λ [Pa]; no
damping, drag, lift, particle radius or contact. Newton's membrane law (Neo-Hookean-like, float32
3D) is not StVK: compare speed, not motion. ``n`` steps (even: the states swap back) replay one
``wp.ScopedCapture`` graph, or plain launches where capture fails (``mode`` says which).
"""

import newton
import numpy as np
import warp as wp

import harness
from warp_fvm.core.geometry import dual_geometry
from warp_fvm.io.scene_build import fixed_mask


class NewtonBeam:
    """A Newton model, solver and two states built from a warp_fvm ``Scene``."""

    def __init__(self, scene, device, use_graph=True):
        self.device = wp.get_device(device)
        mesh, fixed = scene.mesh, fixed_mask(scene)
        mass = np.where(fixed, 0.0, scene.material.density * dual_geometry(mesh).dual_area)
        active = int(newton.ParticleFlags.ACTIVE)
        builder = newton.ModelBuilder(up_axis=newton.Axis.Y,
                                      gravity=(*(scene.gravity or (0.0, 0.0)), 0.0))
        n, m, t = mesh.vertex_count, mesh.triangle_count, mesh.triangles
        builder.add_particles(pos=[(x, y, 0.0) for x, y in mesh.vertices.tolist()],
                              vel=[(0.0, 0.0, 0.0)] * n, mass=mass.tolist(), radius=[0.0] * n,
                              flags=[0 if f else active for f in fixed])
        lam, mu = scene.material.lame()
        builder.add_triangles(t[:, 0], t[:, 1], t[:, 2], tri_ke=[mu] * m, tri_ka=[lam] * m,
                              tri_kd=[0.0] * m, tri_drag=[0.0] * m, tri_lift=[0.0] * m)
        self.model = builder.finalize(device=self.device)
        assert self.model.particle_grid is None and self.model.tri_count == m
        self.solver = newton.solvers.SolverSemiImplicit(self.model, enable_tri_contact=False)
        self.state_0, self.state_1 = self.model.state(), self.model.state()
        self.control, self.dt = self.model.control(), scene.time.dt
        self.use_graph, self.mode = use_graph, "graph" if use_graph else "launches"
        self._graphs = {}

    def _launch(self, n):
        for _ in range(n):
            self.state_0.clear_forces()
            self.solver.step(self.state_0, self.state_1, self.control, None, self.dt)
            self.state_0, self.state_1 = self.state_1, self.state_0

    def step(self, n):
        """Advance n steps (n even); replays a captured graph of n steps where capture works."""
        assert n % 2 == 0, "an even step count keeps state_0 the current state after a replay"
        if self.use_graph and n not in self._graphs:
            try:
                with wp.ScopedCapture(device=self.device) as capture:
                    self._launch(n)
                self._graphs[n] = capture.graph
            except Exception as exc:  # capture unsupported here: fall back to plain launches
                print(f"newton_peer: graph capture failed ({exc}); plain launches")
                self.use_graph, self.mode = False, "launches"
        if self.use_graph:
            wp.capture_launch(self._graphs[n])
        else:
            self._launch(n)


def measure(scene, device, steps, repeats, use_graph=True, min_seconds=0.0):
    """(seconds per step [s], mode, final positions finite) for one scene."""
    beam = NewtonBeam(scene, device, use_graph)
    batch = harness.synced(lambda: beam.step(steps), beam.device)
    per_step = harness.time_batch(batch, repeats, min_seconds=min_seconds) / steps
    return per_step, beam.mode, bool(np.isfinite(beam.state_0.particle_q.numpy()[:, :2]).all())
