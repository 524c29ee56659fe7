"""Block-resident stepping: one launch advances many steps (kernels: ``resident_kernels.py``).

Small meshes and sweeps of small meshes are bound by launches, not by arithmetic: two or three
graph-replayed launches per step cost about 2 µs each on a GPU, far more than the work of a few
hundred triangles. Here one thread block per variant runs all the steps of an output frame in
one launch, its forces accumulated in shared memory. The physics is that of the plain solvers
(the same formulas in the same order: bit for bit on the CPU, to round-off on CUDA).

``CAPACITIES`` bound the vertices of one variant (the shared force tile: 48 KB, the static
shared memory of a CUDA block); ``choose_stepping`` picks resident stepping for explicit
solvers on CUDA when the mesh fits and ``cuda_prefers_resident`` says one block per variant beats
the grid-wide launches (its thresholds are measured, below), and not on the CPU
(``CPU_RESIDENT``, measured by ``benchmarks/step_rate.py``).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .base import check_dt
from .explicit import RK4, SymplecticEuler, Verlet
from .resident_kernels import make_resident_kernels

SHARED_BYTES = 48 * 1024  # static shared memory of one CUDA block
CAPACITIES = (256, 1024, 2048, 4096)  # tile sizes compiled (vertices per variant)
# On the CPU a graph-replayed launch costs about 0.12 µs, so per-phase launches are as fast as
# one resident launch (benchmarks/step_rate.py --stepping launches,resident): auto keeps them.
CPU_RESIDENT = False
# On CUDA (benchmarks/cuda_all.py, H100 and H200 alike, benchmarks/results/cuda/): one body of
# 112 triangles steps in 2.39 µs resident against 4.76 µs launched (2.0x faster); 1,200 triangles
# in 10.3 against 5.0-5.2 µs (2x slower). Resident time grows about 9.7 ns per element from
# 1.3 µs, launches stay near 5 µs up to 8k triangles: the crossover is near 370 elements, and
# auto stays below it. A sweep fills the GPU with one block per variant: 256 variants of 1,200
# triangles run 2.1x faster resident (2.2e10 against 1.05e10 triangle-steps/s), of 112 7.7x.
CUDA_RESIDENT_ELEMENTS = 256  # force elements of a variant up to which CUDA runs resident
CUDA_SWEEP_VARIANTS = 256  # variants from which a sweep runs resident up to ...
CUDA_SWEEP_ELEMENTS = 1200  # ... this many force elements per variant
STEPPINGS = ("auto", "resident", "launches")


def capacity(vertices: int, precision) -> int | None:
    """The smallest tile capacity that holds ``vertices`` vertices per variant in
    ``precision`` (its force accumulator), or None when the shared memory cannot."""
    itemsize = 8 if precision.accumulator == wp.float64 else 4
    limit = SHARED_BYTES // (2 * itemsize)
    return next((c for c in CAPACITIES if vertices <= c <= limit), None)


def capacity_for(model) -> int | None:
    """The tile capacity of ``model`` (its largest variant), or None."""
    return capacity(int(np.max(np.diff(model.vertex_offsets))), model.precision)


def resident_possible(model) -> bool:
    return capacity_for(model) is not None


def choose_stepping(model, method: str, stepping: str = "auto") -> bool:
    """Whether ``method`` runs block-resident on ``model`` (``stepping``: auto, resident or
    launches)."""
    if stepping not in STEPPINGS:
        raise ValueError(f"stepping must be one of {STEPPINGS}, got {stepping!r}")
    eligible = method in RESIDENT and resident_possible(model) and not model.deterministic
    if stepping == "resident":
        if not eligible:
            raise ValueError(f"resident stepping needs an explicit solver, at most "
                             f"{CAPACITIES[-1]} vertices per variant and no deterministic mode")
        return True
    if stepping == "launches" or not eligible:
        return False
    if model.device.is_cuda:
        elements = int(np.max(np.diff(_element_offsets(model))))
        return cuda_prefers_resident(elements, model.variant_count)
    return CPU_RESIDENT


def cuda_prefers_resident(elements: int, variants: int) -> bool:
    """Whether one block per variant (``elements`` force elements each, ``variants`` of them)
    beats per-phase launches on CUDA (the measured thresholds above)."""
    if elements <= CUDA_RESIDENT_ELEMENTS:
        return True
    return variants >= CUDA_SWEEP_VARIANTS and elements <= CUDA_SWEEP_ELEMENTS


def _element_offsets(model) -> np.ndarray:
    """Per variant, where its force elements (triangles or edges) start, [variants + 1]."""
    if model.edge_geometry is None:
        return model.triangle_offsets
    variant = model.triangle_variant[model.edge_geometry.triangle]
    return np.searchsorted(variant, np.arange(model.variant_count + 1))


class _Resident:
    """Mixin: ``advance(state_in, state_out, dt, steps)`` in one launch."""

    resident = True

    def _setup_resident(self, block_dim: int | None) -> None:
        m = self.model
        self.capacity = capacity_for(m)
        self.rk = make_resident_kernels(m.precision, m.law, m.k.batched, m.scheme,
                                        self.capacity, m.deterministic)
        b = self.rk.Blocks()
        dev = m.device
        b.vertex = wp.array(m.vertex_offsets.astype(np.int32), dtype=wp.int32, device=dev)
        b.element = wp.array(_element_offsets(m).astype(np.int32), dtype=wp.int32, device=dev)
        loaded = np.searchsorted(m.loaded_vertices, m.vertex_offsets).astype(np.int32)
        b.loaded = wp.array(loaded, dtype=wp.int32, device=dev)
        b.done = wp.zeros(1, dtype=wp.int32, device=dev)
        self.blocks = b
        if block_dim is None and m.device.is_cpu:
            block_dim = 1  # Warp runs one lane per block on the CPU: no barriers to pay for
        elif block_dim is None:
            biggest = int(max(np.max(np.diff(m.vertex_offsets)),
                              np.max(np.diff(_element_offsets(m)))))
            block_dim = int(min(256, max(64, 32 * -(-biggest // 32))))
        self.block_dim = block_dim
        self.edges = m.edges if m.edges is not None else m.ek_placeholder()

    def step(self, state_in, state_out, dt: float, control=None) -> None:
        self.advance(state_in, state_out, dt, 1, control)

    def _launch(self, kernel, state_in, state_out, dt, steps, control, extra=()) -> None:
        check_dt(dt)
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
            raise ValueError(f"steps must be a whole number >= 1, got {steps!r}")
        m, k = self.model, self.model.k
        wp.launch_tiled(kernel, dim=[m.variant_count],
                        inputs=[m.elements, self.edges, m.nodes, m.loads, self._control(control),
                                self.blocks, k.S(dt), int(steps), state_in.arrays(k),
                                state_out.arrays(k), int(state_out is not state_in), *extra],
                        block_dim=self.block_dim, device=m.device)


class ResidentSymplecticEuler(_Resident, SymplecticEuler):
    """``SymplecticEuler``, many steps per launch."""

    def __init__(self, model, block_dim: int | None = None):
        super().__init__(model)
        self._setup_resident(block_dim)

    def advance(self, state_in, state_out, dt: float, steps: int, control=None) -> None:
        self._launch(self.rk.symplectic_euler, state_in, state_out, dt, steps, control)


class ResidentVerlet(_Resident, Verlet):
    """``Verlet``, many steps per launch (``init_state`` as Verlet's)."""

    def __init__(self, model, block_dim: int | None = None):
        super().__init__(model)
        self._setup_resident(block_dim)

    def advance(self, state_in, state_out, dt: float, steps: int, control=None) -> None:
        for s in (state_in, state_out):
            if s.a.shape[0] != self.model.vertex_count:
                raise RuntimeError("verlet: call solver.init_state() on both states first")
        self._launch(self.rk.verlet, state_in, state_out, dt, steps, control)


class ResidentRK4(_Resident, RK4):
    """``RK4``, many steps per launch."""

    def __init__(self, model, block_dim: int | None = None):
        super().__init__(model)
        self._setup_resident(block_dim)

    def advance(self, state_in, state_out, dt: float, steps: int, control=None) -> None:
        self._launch(self.rk.rk4, state_in, state_out, dt, steps, control,
                     (self.xs, self.vs, self.xa, self.va, self.fe))


RESIDENT = {c.name: c for c in (ResidentSymplecticEuler, ResidentVerlet, ResidentRK4)}
