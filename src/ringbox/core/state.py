"""The state of a simulation: particles, the forces carried from step to step, the time, and
the counters of the run loop. One object, written to and read from the run file's checkpoint
by ``to_checkpoint`` / ``from_checkpoint``: construction, checkpoint and resume all go through
it, so a field is added in one place.

``radius`` and ``mass`` are the particles' radii and masses (N,), Hill units, with a size
distribution; None for the paper's equal spheres (radius RingConfig.r_p, mass units.MASS), which
keeps their checkpoints and their kernels what they were.

``g`` and ``jg`` are what the integrator carries: Hermite the self-gravity and its jerk at the
current state (from the predicted state, updated after collisions); SEI the last kick's
gravity (for inspection) and zeros. ``a2`` and ``a3``, the full acceleration's second and third
time derivatives at the current state, are carried by Hermite with Aarseth's step criterion
(from the last step's Hermite interpolation); None otherwise, and before the first such step.
``far_kick_t`` is the time of SEI's last far kick with ``far_every`` > 1 (the next one's
weight is the time since; NaN before the first, and in a file older than the key).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .config import ConfigError

# the checkpoint's arrays, each (N, 3) float64 but ``id`` (N,) int64; with sizes also
# ``radius`` and ``mass``, (N,) float64
_ARRAYS = ("pos", "vel", "g", "jg")
_SIZED = ("radius", "mass")
_DERIVATIVES = ("a2", "a3")  # Hermite with hermite_step="aarseth", (N, 3) float64
_TALLIES = ("flux_since_sample", "dissipated_since_sample", "overlap_work_since_sample")


@dataclass
class State:
    pos: np.ndarray
    vel: np.ndarray
    g: np.ndarray
    jg: np.ndarray
    ids: np.ndarray
    t: float = 0.0
    n_steps: int = 0
    # cadence bookkeeping: index of the next event of each kind (Simulation.run)
    i_sample: int = 0
    i_snapshot: int = 0
    i_checkpoint: int = 0
    # what the next timeseries sample reports about the steps since the last
    coll_since_sample: int = 0
    overlap_since_sample: float = 0.0
    eps_since_sample: float = 0.0  # the sum of those collisions' epsilons (their mean)
    # the viscosity's and the energy budget's tallies since the last sample (kernels/
    # collisions.py TALLY_*; core/transport.py): the impacts' sum of separation x impulse
    # (xy), the kinetic energy they dissipated, the energy overlap removal added, and the
    # time of the last sample (NaN in a file older than them: that row's rates are NaN)
    flux_since_sample: float = 0.0
    dissipated_since_sample: float = 0.0
    overlap_work_since_sample: float = 0.0
    t_last_sample: float = float("nan")
    last_dt: float = 0.0
    rng_state: str | None = field(default=None)  # the initial conditions' generator (JSON)
    # the run's warnings so far (core/runaway.py's records: dicts with at least kind, t, message)
    warnings: list[dict] = field(default_factory=list)
    radius: np.ndarray | None = None
    mass: np.ndarray | None = None
    a2: np.ndarray | None = None
    a3: np.ndarray | None = None
    far_kick_t: float = float("nan")

    @property
    def n(self) -> int:
        return len(self.pos)

    @property
    def sized(self) -> bool:
        """Whether the particles carry their own radii and masses."""
        return self.radius is not None

    def to_checkpoint(self) -> dict:
        """Everything needed to continue bit for bit (the run file's /checkpoint group)."""
        return {"pos": self.pos, "vel": self.vel, "g": self.g, "jg": self.jg, "id": self.ids,
                "t": float(self.t), "n_steps": int(self.n_steps),
                "i_sample": self.i_sample, "i_snapshot": self.i_snapshot,
                "i_checkpoint": self.i_checkpoint,
                "coll_since_sample": int(self.coll_since_sample),
                "overlap_since_sample": float(self.overlap_since_sample),
                "eps_since_sample": float(self.eps_since_sample),
                "flux_since_sample": float(self.flux_since_sample),
                "dissipated_since_sample": float(self.dissipated_since_sample),
                "overlap_work_since_sample": float(self.overlap_work_since_sample),
                "t_last_sample": float(self.t_last_sample),
                "last_dt": float(self.last_dt),
                "rng_state": self.rng_state or "", "warnings": list(self.warnings),
                **({"radius": self.radius, "mass": self.mass} if self.sized else {}),
                **({"a2": self.a2, "a3": self.a3} if self.a2 is not None else {}),
                **({"far_kick_t": float(self.far_kick_t)} if math.isfinite(self.far_kick_t)
                   else {})}

    @classmethod
    def from_checkpoint(cls, ck: dict, source="the checkpoint") -> State:
        """The state a ``to_checkpoint`` dict describes; ConfigError naming what is missing or
        malformed."""
        missing = [k for k in (*_ARRAYS, "id", "t", "n_steps", "i_sample", "i_snapshot",
                               "i_checkpoint", "coll_since_sample", "overlap_since_sample",
                               "last_dt") if k not in ck]
        if missing:
            raise ConfigError(f"{source} lacks {', '.join(missing)}; it cannot be resumed.")
        try:
            arrays = {k: np.ascontiguousarray(ck[k], dtype=np.float64) for k in _ARRAYS}
            ids = np.asarray(ck["id"])
            scalars = dict(t=float(ck["t"]), n_steps=_count(ck["n_steps"]),
                           i_sample=_count(ck["i_sample"]), i_snapshot=_count(ck["i_snapshot"]),
                           i_checkpoint=_count(ck["i_checkpoint"]),
                           coll_since_sample=_count(ck["coll_since_sample"]),
                           overlap_since_sample=float(ck["overlap_since_sample"]),
                           # 0 in a file older than the mean epsilon
                           eps_since_sample=float(ck.get("eps_since_sample", 0.0)),
                           # 0 and NaN in a file older than the transport tallies
                           **{k: float(ck.get(k, 0.0)) for k in _TALLIES},
                           t_last_sample=float(ck.get("t_last_sample", math.nan)),
                           last_dt=float(ck["last_dt"]),
                           far_kick_t=float(ck.get("far_kick_t", math.nan)))
        except (TypeError, ValueError, OverflowError):
            raise ConfigError(f"{source} holds a value of the wrong kind (a number expected); "
                              "it cannot be resumed.") from None
        n = len(ids) if ids.ndim == 1 else -1
        bad = [k for k, a in arrays.items() if a.shape != (n, 3)]
        if ids.ndim != 1 or not np.issubdtype(ids.dtype, np.integer) or bad:
            raise ConfigError(f"{source} holds arrays of the wrong shape ({', '.join(bad) or 'id'}"
                              f"; expected ({n}, 3) for {n} ids); it cannot be resumed.")
        # One NaN spreads to every particle within a step (gravity sums over all of them), and
        # the run would go on with exit status 0: refuse it here.
        nonfinite = [k for k, a in arrays.items() if not np.isfinite(a).all()]
        nonfinite += [k for k in ("t", "overlap_since_sample", "eps_since_sample", "last_dt",
                                  *_TALLIES)
                      if not np.isfinite(scalars[k])]
        if math.isinf(scalars["far_kick_t"]):  # NaN (or absent): no far kick yet
            nonfinite.append("far_kick_t")
        if nonfinite:
            raise ConfigError(f"{source} holds non-finite values (NaN or inf) in "
                              f"{', '.join(nonfinite)}; it cannot be resumed.")
        rng_state = ck.get("rng_state") or None
        if rng_state is not None and not isinstance(rng_state, str):
            raise ConfigError(f"{source} holds an rng_state that is not a string; it cannot be "
                              "resumed.")
        return cls(**arrays, ids=ids.astype(np.int64, copy=False), **scalars,
                   rng_state=rng_state, warnings=_warnings(ck, scalars["t"], source),
                   **_sizes(ck, n, source), **_derivatives(ck, n, source))


def _derivatives(ck: dict, n: int, source: str) -> dict:
    """The checkpoint's a2 and a3 arrays, both or neither, (n, 3) finite."""
    return _optional_pair(ck, _DERIVATIVES, (n, 3), "a2 or a3", source)


def _sizes(ck: dict, n: int, source: str) -> dict:
    """The checkpoint's radius and mass arrays, both or neither, (n,) finite and positive."""
    return _optional_pair(ck, _SIZED, (n,), "radii or masses", source, positive=True)


def _optional_pair(ck: dict, keys: tuple[str, str], shape: tuple, what: str, source: str,
                   positive: bool = False) -> dict:
    """Two checkpoint arrays that come together or not at all, of ``shape``, finite (and
    positive); ConfigError naming what is wrong."""
    present = [k for k in keys if k in ck]
    if not present:
        return {}
    if len(present) == 1:
        other = keys[1 - keys.index(present[0])]
        raise ConfigError(f"{source} holds {present[0]} without {other}; it cannot be "
                          "resumed.")
    try:
        out = {k: np.ascontiguousarray(ck[k], dtype=np.float64) for k in keys}
    except (TypeError, ValueError):
        raise ConfigError(f"{source} holds {what} that are not numbers; it cannot be "
                          "resumed.") from None
    for k, a in out.items():
        if a.shape != shape or not (np.isfinite(a).all() and (not positive or (a > 0).all())):
            shown = f"({shape[0]},)" if len(shape) == 1 else str(shape)
            raise ConfigError(f"{source} holds a {k} array that is not {shown} finite"
                              f"{' and positive' if positive else ''}; it cannot be resumed.")
    return out


def _warnings(ck: dict, t: float, source: str) -> list[dict]:
    """The checkpoint's warnings up to its time (a runaway stop's record is later: the step
    that ran away is taken again on resume); none in a file older than warnings."""
    found = ck.get("warnings", [])
    if not (isinstance(found, list) and all(isinstance(w, dict) and isinstance(w.get("t"), float)
                                            and isinstance(w.get("kind"), str) for w in found)):
        raise ConfigError(f"{source} holds a malformed warnings list; it cannot be resumed.")
    return [w for w in found if w["t"] <= t]


def _count(value) -> int:
    """A non-negative integer stored as a number (an integer-valued float is accepted)."""
    if isinstance(value, bool | str | bytes):
        raise TypeError(value)
    v = int(value)
    if v != value or v < 0:
        raise ValueError(value)
    return v
