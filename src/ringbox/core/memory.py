"""The peak memory a run needs, estimated from its config before anything is allocated.

``check_memory(cfg)`` refuses (ConfigError) a config whose estimate exceeds this machine's
memory; ``ringbox run`` and ``initial_conditions`` call it. The estimate adds the parts that
grow with the config: the particles and the step's arrays (per particle, by integrator), the
tree's split data, float32 direct gravity's buffers, SEI's near sum (far_every > 1), the
collision kernel's 2-D cell grid, the initial conditions' 3-D grid, and the run file's buffer
of snapshots and rows between commits.
The per-particle constants are peak-RSS measurements (docs/validation/input_bounds.md); the
cell counts repeat the kernels' own formulas.
"""

from __future__ import annotations

import math
import os

from .config import ConfigError, RingConfig
from .gravity import solver_class
from .integrators import INTEGRATORS

GIB = 2.0**30
# The sizes below: docs/validation/input_bounds.md (Memory), with the measurements.
# Python, numpy, numba and the compiled kernels: 180-190 MB of resident memory, measured.
PROCESS_BYTES = 256 * 2**20
# Per particle by integrator (Integrator.bytes_per_particle) and by solver
# (GravitySolver.memory_bytes): kept with the parts they measure.
# The collision kernel's 2-D grid (_cell_grid: count, start, fill, int64) and the initial
# conditions' 3-D grid (head, int64), per cell.
COLLISION_CELL_BYTES = 24
# With a size distribution: radius and mass (float64) in the state, their copies in the
# checkpoint being written and in the run file's /particles, per particle.
SIZED_BYTES = 48
INITIAL_CELL_BYTES = 8
# A buffered snapshot (pos, vel float64 and id int64 copies) per particle, and a buffered
# timeseries row (a dict of 8 Python numbers) and a row read back at the end.
SNAPSHOT_BYTES = 56
ROW_BYTES = 700
ROW_READ_BYTES = 64


def collision_cells(cfg: RingConfig) -> float:
    """Cells of kernels/collisions.py's _cell_grid (a float: it may be astronomically many)."""
    d = 2.0 * cfg.r_p

    def side(length):
        ratio = length / d
        return max(3.0, float(math.floor(ratio))) if math.isfinite(ratio) else math.inf

    return side(cfg.lx) * side(cfg.ly)


def estimate(cfg: RingConfig) -> dict[str, float]:
    """The peak memory of a run of ``cfg``, in bytes, by part (their sum is the estimate)."""
    # the kernels' own constants and formulas (imported here: they bring numba)
    from .initial import initial_grid

    n = cfg.n
    parts = {"process": float(PROCESS_BYTES),
             "particles": float(n * INTEGRATORS[cfg.integrator].bytes_per_particle)}
    solver = solver_class(cfg.gravity, cfg.gravity_precision)
    sized = not cfg.sizes.uniform
    own = solver.memory_bytes(cfg, masses=sized) if solver is not None else 0.0
    if own:
        parts[f"gravity {solver.name}"] = own
    if cfg.far_every > 1:  # SEI's near pairs (gravity/split.py)
        from .gravity.split import NearFarSplit

        parts["near pairs"] = NearFarSplit.memory_bytes(cfg)
    if sized:  # the state's radius and mass, the checkpoint's and the run file's copies
        parts["radii and masses"] = float(n * SIZED_BYTES)
    if cfg.collisions:
        parts["collision cells"] = COLLISION_CELL_BYTES * collision_cells(cfg)
    ncx, ncy, ncz = initial_grid(cfg)
    parts["initial cells"] = float(INITIAL_CELL_BYTES) * float(ncx * ncy * ncz)
    # between two commits the writer holds every snapshot and row since the last one
    snapshots = min(math.ceil(cfg.orbits / cfg.snapshot_every),
                    math.floor(cfg.checkpoint_every / cfg.snapshot_every)) + 1
    rows = min(math.ceil(cfg.orbits / cfg.sample_every),
               math.floor(cfg.checkpoint_every / cfg.sample_every)) + 1
    parts["run file buffer"] = float(snapshots * SNAPSHOT_BYTES * n + rows * ROW_BYTES)
    parts["timeseries read"] = float((math.ceil(cfg.orbits / cfg.sample_every) + 2)
                                     * ROW_READ_BYTES)
    return parts


def available_bytes() -> int:
    """This machine's memory: physical memory (os.sysconf), or a smaller cgroup limit."""
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    try:
        with open("/sys/fs/cgroup/memory.max") as f:  # cgroup v2; "max" when unlimited
            limit = f.read().strip()
        if limit.isdigit():
            total = min(total, int(limit))
    except OSError:
        pass
    return total


def check_memory(cfg: RingConfig, available: float | None = None) -> float:
    """The estimated peak memory of ``cfg`` in bytes; ConfigError if it exceeds ``available``
    (default: ``available_bytes()``), naming both in GiB and the largest part."""
    parts = estimate(cfg)
    need = sum(parts.values())
    have = available_bytes() if available is None else available
    if need > have:
        part, size = max(parts.items(), key=lambda kv: kv[1])
        raise ConfigError(
            f"This run needs about {need / GIB:.3g} GiB of memory ({part} {size / GIB:.3g} GiB; "
            f"n = {cfg.n}, box {cfg.lx:.6g} x {cfg.ly:.6g} r_h, rh_ratio = {cfg.rh_ratio:.6g}) "
            f"but this machine has {have / GIB:.3g} GiB; make it smaller."
        )
    return need
