"""RingConfig: the validated parameters of one run, with TOML and JSON-dict round trips."""

from __future__ import annotations

import math
import numbers
import os
import stat
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np
import tomli_w

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

from . import cadence, units
from .collision_laws import BRIDGES_EXPONENT, COLLISION_LAWS, EXPONENT_RANGE
from .gravity import GRAVITY_SOLVERS, gravity_choices, precision_choices, solver_class
from .gravity.tree import MULTIPOLES as TREE_MULTIPOLES
from .integrators import INTEGRATORS
from .sizes import (
    DEFAULT_SIZE_INDEX,
    MAX_SIZE_RATIO,
    SIZE_DISTRIBUTIONS,
    SIZE_INDEX_RANGE,
    make_distribution,
)

# Defaults of the user-facing parameters; the numerics are provisional until the convergence
# study fixes them.
DEFAULT_TAU = 0.4
DEFAULT_BOX = 68.3  # r_h: the paper's square box for rh_ratio = 0.82 (L = 112 m)
DEFAULT_EPSILON = 0.5
DEFAULT_RH_RATIO = 0.82
DEFAULT_SEED = 1
DEFAULT_GRAVITY = "direct"
DEFAULT_INTEGRATOR = "hermite"
DEFAULT_ALPHA = 0.02
DEFAULT_DT_MAX = 0.02
# SEI's fixed step, 1/Omega: 1000 steps an orbit (REBOUND's shearing-sheet value). Measured on
# Table 1's tau 0.4 case (validation/sei_dt.py, docs/validation/sei_dt.md): the deepest overlap
# grows linearly with the step (0.37, 0.18, 0.10, 0.048, 0.027 of 2 r_p at 250 ... 4000 steps an
# orbit), the equilibrium vx_rms does not move beyond its error; at 1000 overlaps stay below 10%
# and vx_rms over 20 orbits, 3.03 (seeds 1-3; 2.96 at 2000 steps), agrees with Hermite's 3.08
# (seeds 1-2) and REBOUND's 3.13, fluctuation 0.3 (validation/sei_table1.py). 1000 also divides
# the default sample cadence (0.016 orbit = 16 steps), so no step is shortened between samples.
# At tau 1.2 (N 21290, from one relaxed state) vx_rms is on the same plateau from t_K/500 to
# t_K/4000 (5.60-5.86, errors 0.07-0.19; docs/validation/collision_checks.md); the overlaps are
# kept shallow by the collision checks within the step (DEFAULT_COLLISION_CHECKS).
DEFAULT_DT_SEI = units.T_ORBIT / 1000
DEFAULT_ETA_COLL = 0.05
# Hermite's step criterion: "eq10", the paper's alpha |a| / |da/dt|, or "aarseth", Aarseth's
# standard criterion (Makino & Aarseth 1992) from the acceleration's first three derivatives,
# h = sqrt(eta_aarseth (|a| |a2| + |a1|^2) / (|a1| |a3| + |a2|^2)), which does not collapse
# where |a| passes near zero (integrators/hermite.py; docs/validation/hermite_step.md).
HERMITE_STEP_CHOICES = ("eq10", "aarseth")
DEFAULT_HERMITE_STEP = "eq10"
# Aarseth's eta, the usual 0.02 (h ~ sqrt(eta)): on the free epicycles 230 steps for 32 / Omega
# against Eq. 10's 31221 at alpha 0.02, errors 9e-5 and 4e-9; on the ring (Table 1, tau 0.4) 3x
# Eq. 10's steps, because the nearest-image force jumps when a pair crosses half the box and
# a2, a3 are differences of a (docs/validation/hermite_step.md). So Eq. 10 stays the default.
DEFAULT_ETA_AARSETH = 0.02
MIN_ETA_AARSETH = 1e-6  # as MIN_ALPHA: a smaller one makes steps too short to end a run
DEFAULT_COLLISION_SWEEPS = 1
# Collisions resolved 4 times a step of integrator="sei" (integrators/sei.py, from one candidate
# search, contacts.py): at tau 1.2 (N 21290) the deepest overlap of a step falls from 0.116 of a
# diameter (median 0.070) with one check to 0.021 (median 0.011), at 1.07x the cost of a step
# (docs/validation/collision_checks.md). Run files from before the key keep one (runfile.py).
DEFAULT_COLLISION_CHECKS = 4
DEFAULT_TREE_THETA = 0.5  # kernels.tree.TREE_THETA; docs/performance/tree_accuracy.md
# The expansion of a tree node taken whole in SEI's acceleration walk (kernels.tree.MULTIPOLES):
# "quadrupole" adds each node's traceless quadrupole (no jerk: SEI only): 5-12x smaller force
# errors at the same tree_theta for 1.0-1.3x the walk; theta 0.8 with it matches the
# monopole's error at 0.5 but is no faster in the group walk (docs/performance/tree_accuracy.md,
# "Quadrupoles in the walk"). An accuracy option; the default stays the monopole.
TREE_MULTIPOLE_CHOICES = TREE_MULTIPOLES
DEFAULT_TREE_MULTIPOLE = TREE_MULTIPOLES[0]
# Precision of the pair arithmetic of gravity="direct" under integrator="sei" (the kick's
# acceleration-only kernel). float32 pair maths (positions rounded to float32, sums in float32,
# each pair once) is 3.4-5x faster than float64 (kernel alone, docs/validation/accuracy.md); its
# force error, median 2e-7-8e-7 and 99th percentile 1e-6-1e-5 of |a|, is a thousand times below
# the tree's at theta 0.5, and over 3-4 seeds it moves the mean vx_rms of whole runs by
# -0.04 +- 0.06 (Table 1 tau 0.4) and +0.05 +- 0.31 (tau 1.2, N 2460), overlaps unchanged
# (validation/accuracy.py). The default stays float64: the exact reference, and what every
# committed run used. With gravity="tree", float32 sums the walk's interaction lists (the bulk
# of its pair terms) in float32: 1.5e-7 of |a| median beside the tree's 2e-3
# (docs/performance/tree_accuracy.md); over 4 seeds of Table 3's N 2460 it moves vx_rms by
# +0.065 +- 0.091 (docs/validation/table3_tree32.md). --fastest keeps the float64 tree until
# its crossover with direct32 is measured and the Table 3 rows that pin the method are remade.
DEFAULT_GRAVITY_PRECISION = "float64"
DEFAULT_SLAB_THICKNESS = 20.0
DEFAULT_MAX_FILLING = 0.25
DEFAULT_V_INIT = 5.0
DEFAULT_Q_INIT_MIN = 2.0
DEFAULT_ORBITS = 10.0
DEFAULT_SAMPLE_EVERY = 0.016  # the paper's cadence (Fig. 6)
DEFAULT_SNAPSHOT_EVERY = 1.0
DEFAULT_CHECKPOINT_EVERY = 0.5

# the names come from the registries: a new integrator, solver or law is accepted here by
# being registered there
GRAVITY_CHOICES = gravity_choices()
INTEGRATOR_CHOICES = tuple(INTEGRATORS)
GRAVITY_PRECISION_CHOICES = precision_choices()
RESTITUTION_CHOICES = tuple(COLLISION_LAWS)
DEFAULT_RESTITUTION = "constant"
# The speed-dependent laws' parameters (collision_laws.py), in Hill units. v_c has no default
# in Hill units (Bridges' 0.0077 cm/s needs the ring's r_h Omega): 0 means not given, and
# "bridges" and "power" refuse it. The power law's exponent defaults to Bridges' 0.234; no floor
# by default (the laws as published).
DEFAULT_RESTITUTION_VC = 0.0
DEFAULT_RESTITUTION_EXPONENT = BRIDGES_EXPONENT
DEFAULT_RESTITUTION_FLOOR = 0.0
# Particle sizes (sizes.py): equal spheres of radius r_p = 1 / (2 rh_ratio), the paper's, unless
# size_distribution = "power" (dN/dr ~ r^-size_index from r_p / size_ratio to r_p).
SIZE_CHOICES = tuple(SIZE_DISTRIBUTIONS)
DEFAULT_SIZE_DISTRIBUTION = "equal"
DEFAULT_SIZE_RATIO = 1.0
DERIVED_CHOICES = ("n", "tau", "lx", "ly", "box")
MIN_BOX_DIAMETERS = 3  # cell lists need at least 3 cells of one diameter per side

_SET = ("n", "tau", "lx", "ly")  # tau = n pi r_p^2 / (lx ly): three of these fix the fourth

# Bounds on what a user can type; each is justified in docs/validation/input_bounds.md.
MAX_N = 2**53  # a derived n comes from a float, whose integers are exact up to 2**53
MAX_SEED = 2**63  # seeds below 2**63: an int64 in the run file and the checkpoint's JSON
MAX_COLLISION_SWEEPS = 1000  # each sweep is one more pass over the step's overlapping pairs
MAX_COLLISION_CHECKS = 64  # each check is one more collision search a step
# SEI's multiple time steps (integrators/sei.py, gravity/split.py): the far part of the
# self-gravity (beyond near_radius) kicks every far_every steps, the near part every step.
# 1 is the plain SEI step (no split), the default; the accuracy of larger values against the
# plain step and the costs: docs/validation/far_every.md.
DEFAULT_FAR_EVERY = 1
MAX_FAR_EVERY = 64  # a far kick every 64 t_K / 1000 already spans a tenth of the wakes' period
DEFAULT_NEAR_RADIUS = 3.0  # r_h: beyond a few Hill radii (docs/validation/far_every.md)
MIN_ALPHA = 1e-3  # Eq. 10's coefficient: 10x below the finest step study (0.01)
MIN_ETA_COLL = 1e-3  # the collision step cap: 25x below the finest step study (0.025)
MAX_STEPS = 10**9  # the fewest steps a run may need (orbits t_K / its longest step)
MAX_ORBITS = 1e5  # the end of a run and every cadence, in orbits
MAX_Q_INIT = 100.0  # initial Toomre Q; the paper starts at Q >= 2
MAX_V_INIT = 1e100  # r_h Omega: squares and their sums stay finite for any n
# The physically sensible range of rh_ratio (Saturn's rings, Eq. 6): outside it a RingConfig
# warns (RingboxWarning); docs/validation/input_bounds.md gives the reasons.
RH_RATIO_SENSIBLE = (0.5, 1.1)
# A config file is a few hundred bytes: refuse anything else before reading it.
MAX_CONFIG_BYTES = 2**20
# The step that bounds the number of steps of a run, by integrator (the least number of steps
# is orbits t_K / that step): SEI's fixed step, Hermite's cap.
class ConfigError(ValueError):
    """An invalid configuration; the message is one sentence naming the key(s) and value(s)."""


class RingboxWarning(UserWarning):
    """A valid configuration outside the physically sensible range (the run goes ahead)."""


class _Unset:
    """Marks a parameter the user did not give (None means "derive it")."""

    def __repr__(self) -> str:
        return "UNSET"


UNSET = _Unset()


def shown(value) -> str:
    """repr(value), shortened when long (a 400-digit integer)."""
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:12]}...{text[-6:]} ({len(text)} characters)"


def real_number(name, value):
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{name} must be a number, got {shown(value)}.")
    try:
        x = float(value)
    except (OverflowError, ValueError, TypeError):  # an int beyond float64, an odd Real
        x = math.inf
    if not math.isfinite(x):
        raise ConfigError(f"{name} must be finite, got {shown(value)}.")
    return x


def _integer(name, value):
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{name} must be an integer, got {shown(value)}.")
    if isinstance(value, numbers.Integral):
        x = int(value)  # exact, however many digits: the bounds below are checked on it
    else:
        f = real_number(name, value)
        if not f.is_integer():
            raise ConfigError(f"{name} must be an integer, got {shown(value)}.")
        x = int(f)
    return x  # every integer key has an upper bound (_RULES, _UPPER)


def _boolean(name, value):
    if not isinstance(value, bool | np.bool_):
        raise ConfigError(f"{name} must be true or false, got {value!r}.")
    return bool(value)


def _choice(choices):
    def check(name, value):
        if value not in choices:
            raise ConfigError(f"{name} must be one of {', '.join(choices)}; got {value!r}.")
        return value

    return check


# name: (type check, bound as text, bound) for every input but the (n, tau, lx, ly) set's Nones.
_RULES = {
    "tau": (real_number, "> 0", lambda x: x > 0),
    "epsilon": (real_number, "in [0, 1]", lambda x: 0 <= x <= 1),
    "rh_ratio": (real_number, "> 0", lambda x: x > 0),
    "lx": (real_number, "> 0", lambda x: x > 0),
    "ly": (real_number, "> 0", lambda x: x > 0),
    "n": (_integer, "> 0", lambda x: x > 0),
    "seed": (_integer, ">= 0", lambda x: x >= 0),
    "gravity": (_choice(GRAVITY_CHOICES), None, None),
    "collisions": (_boolean, None, None),
    "collision_backtrack": (_boolean, None, None),
    "record_viscosity": (_boolean, None, None),
    "integrator": (_choice(INTEGRATOR_CHOICES), None, None),
    "gravity_precision": (_choice(GRAVITY_PRECISION_CHOICES), None, None),
    "restitution": (_choice(RESTITUTION_CHOICES), None, None),
    "restitution_vc": (real_number, ">= 0 (r_h Omega; 0: not given)", lambda x: x >= 0),
    # (0, 1]: the rebound speed never falls as the impact speed grows (collision_laws.py)
    "restitution_exponent": (real_number, f"in ({EXPONENT_RANGE[0]:g}, {EXPONENT_RANGE[1]:g}]",
                             lambda x: EXPONENT_RANGE[0] < x <= EXPONENT_RANGE[1]),
    "restitution_floor": (real_number, "in [0, 1]", lambda x: 0 <= x <= 1),
    "size_distribution": (_choice(SIZE_CHOICES), None, None),
    "size_ratio": (real_number, f"in [1, {MAX_SIZE_RATIO:g}] (r_max / r_min)",
                   lambda x: 1 <= x <= MAX_SIZE_RATIO),
    "size_index": (real_number, f"in [{SIZE_INDEX_RANGE[0]:g}, {SIZE_INDEX_RANGE[1]:g}]",
                   lambda x: SIZE_INDEX_RANGE[0] <= x <= SIZE_INDEX_RANGE[1]),
    # below MIN_ALPHA and MIN_ETA_COLL a step is too short to end a run; above 1 it outruns
    # the time scale it is meant to resolve (docs/validation/input_bounds.md)
    "alpha": (real_number, f"in [{MIN_ALPHA:g}, 1]", lambda x: MIN_ALPHA <= x <= 1),
    "dt_max": (real_number, "in (0, pi) (half an orbit)", lambda x: 0 < x < math.pi),
    "dt_sei": (real_number, "in (0, pi) (half an orbit)", lambda x: 0 < x < math.pi),
    "eta_coll": (real_number, f"in [{MIN_ETA_COLL:g}, 1)", lambda x: MIN_ETA_COLL <= x < 1),
    "hermite_step": (_choice(HERMITE_STEP_CHOICES), None, None),
    "eta_aarseth": (real_number, f"in [{MIN_ETA_AARSETH:g}, 1]",
                    lambda x: MIN_ETA_AARSETH <= x <= 1),
    # more sweeps than MAX_COLLISION_SWEEPS only repeat passes (and 2**63 wraps the kernel's
    # int64 loop count to nothing)
    "collision_sweeps": (_integer, f"in [1, {MAX_COLLISION_SWEEPS}]",
                         lambda x: 1 <= x <= MAX_COLLISION_SWEEPS),
    "collision_checks": (_integer, f"in [1, {MAX_COLLISION_CHECKS}]",
                         lambda x: 1 <= x <= MAX_COLLISION_CHECKS),
    "far_every": (_integer, f"in [1, {MAX_FAR_EVERY}]", lambda x: 1 <= x <= MAX_FAR_EVERY),
    "near_radius": (real_number, "> 0 (r_h)", lambda x: x > 0),
    # above 1 a node could be taken whole by a particle inside it (kernels/tree.py)
    "tree_theta": (real_number, "in [0, 1]", lambda x: 0 <= x <= 1),
    "tree_multipole": (_choice(TREE_MULTIPOLE_CHOICES), None, None),
    "slab_thickness": (real_number, "> 2 (particle radii)", lambda x: x > 2),
    "max_filling": (real_number, "in (0, 0.5)", lambda x: 0 < x < 0.5),
    "v_init": (real_number, f"in [0, {MAX_V_INIT:g}]", lambda x: 0 <= x <= MAX_V_INIT),
    "q_init_min": (real_number, f"in [0, {MAX_Q_INIT:g}]", lambda x: 0 <= x <= MAX_Q_INIT),
    "orbits": (real_number, "> 0", lambda x: x > 0),
    "sample_every": (real_number, "> 0", lambda x: x > 0),
    "snapshot_every": (real_number, "> 0", lambda x: x > 0),
    "checkpoint_every": (real_number, "> 0", lambda x: x > 0),
}
_CADENCES = ("sample_every", "snapshot_every", "checkpoint_every")
# name: (bound as text, bound): the upper bounds, checked after _RULES' (whose words they keep)
_UPPER = {
    "n": ("at most 2**53 (MAX_N)", lambda x: x <= MAX_N),
    "seed": ("below 2**63 (MAX_SEED)", lambda x: x < MAX_SEED),
    "orbits": (f"at most {MAX_ORBITS:g} (MAX_ORBITS)", lambda x: x <= MAX_ORBITS),
    **{name: (f"at most {MAX_ORBITS:g} orbits (MAX_ORBITS)", lambda x: x <= MAX_ORBITS)
       for name in _CADENCES},
}


def _check(name, value):
    convert, *lower = _RULES[name]
    x = convert(name, value)
    for text, ok in (lower, _UPPER.get(name, (None, None))):
        if ok is not None and not ok(x):
            raise ConfigError(f"{name} must be {text}, got {shown(value)}.")
    return x


def _positive_finite(x) -> bool:
    return isinstance(x, numbers.Real) and math.isfinite(x) and x > 0


def _or_inf(compute) -> float:
    """compute(), or inf where its float arithmetic overflows or divides by zero."""
    try:
        return compute()
    except (OverflowError, ZeroDivisionError):
        return math.inf


@dataclass(frozen=True, kw_only=True)
class RingConfig:
    """Validated, resolved parameters of one ring simulation (Hill units; cadences in orbits).

    The set (n, tau, lx, ly) is tied by tau = n pi r_p^2 / (lx ly) (Eq. 5). Give some of the
    four; leave the others out (or pass None: "derive this one"). Resolution:

    1. All four given: ConfigError (over-determined).
    2. n and tau both given: the box is derived. If one side is given the other follows; if
       neither, the box is square. tau is then exact. ``derived`` is "lx", "ly" or "box".
    3. Otherwise (if neither n nor tau is given, tau defaults to 0.4): a missing side equals the
       other given side, or both are 68.3. With n given, tau is derived (``derived`` = "tau").
       With tau given, n = round(tau lx ly / (pi r_p^2)), at least 1, and tau becomes the actual
       optical depth of that n (``derived`` = "n"); ``tau_requested`` keeps the tau asked for.
    4. A None that cannot be derived (a side without both n and tau; tau=None without n;
       n=None with tau=None): ConfigError (under-determined).

    ``tau_requested`` is the tau that went in (given or defaulted), None when tau was derived.
    After resolution the initial slab's volume filling factor
    phi = n (4/3 pi r_p^3) / (lx ly slab_thickness r_p) must be <= max_filling, and each side of
    the box must be at least 3 particle diameters.

    Fields are keyword-only. Use ``cfg.replace(...)``, not ``dataclasses.replace``: the latter
    passes the derived quantity back in and so over-determines the set.
    """

    tau: float | None = UNSET
    epsilon: float = DEFAULT_EPSILON
    rh_ratio: float = DEFAULT_RH_RATIO
    lx: float | None = UNSET
    ly: float | None = UNSET
    n: int | None = UNSET
    seed: int = DEFAULT_SEED
    gravity: str = DEFAULT_GRAVITY
    collisions: bool = True
    integrator: str = DEFAULT_INTEGRATOR
    alpha: float = DEFAULT_ALPHA  # Eq. 10 step coefficient
    dt_max: float = DEFAULT_DT_MAX  # step cap, 1/Omega
    dt_sei: float = DEFAULT_DT_SEI  # the fixed step of integrator="sei", 1/Omega
    eta_coll: float = DEFAULT_ETA_COLL  # largest approach per step, as a fraction of 2 r_p
    hermite_step: str = DEFAULT_HERMITE_STEP  # Hermite's criterion: "eq10" or "aarseth"
    eta_aarseth: float = DEFAULT_ETA_AARSETH  # hermite_step="aarseth"'s coefficient
    collision_sweeps: int = DEFAULT_COLLISION_SWEEPS
    # SEI only: collisions are resolved this many times a step, evenly (1: at its end)
    collision_checks: int = DEFAULT_COLLISION_CHECKS
    # SEI only: the far self-gravity (beyond near_radius, r_h) kicks every far_every steps
    far_every: int = DEFAULT_FAR_EVERY
    near_radius: float = DEFAULT_NEAR_RADIUS
    # resolve each impact at its contact time within the step, not by Eqs. 8-9's overlap
    # removal at its end (kernels/collisions.py: _bounce_at_contact); off: the paper's method
    collision_backtrack: bool = False
    # the viscosity and energy-budget columns of the timeseries (core/transport.py): the
    # gravitational part costs one stress evaluation of the solver per sample
    record_viscosity: bool = True
    tree_theta: float = DEFAULT_TREE_THETA  # opening angle of gravity="tree" (0: exact)
    tree_multipole: str = DEFAULT_TREE_MULTIPOLE  # the tree's expansion; quadrupole: sei only
    gravity_precision: str = DEFAULT_GRAVITY_PRECISION  # float32: sei only
    restitution: str = DEFAULT_RESTITUTION  # the collision law (collision_laws.py): epsilon
    restitution_vc: float = DEFAULT_RESTITUTION_VC  # bridges, power: v_c, r_h Omega (0: none)
    restitution_exponent: float = DEFAULT_RESTITUTION_EXPONENT  # power: eps = (v/v_c)^-this
    restitution_floor: float = DEFAULT_RESTITUTION_FLOOR  # every law: eps >= this
    size_distribution: str = DEFAULT_SIZE_DISTRIBUTION  # sizes.py: "equal" or "power"
    size_ratio: float = DEFAULT_SIZE_RATIO  # power: r_max / r_min (r_max = r_p)
    size_index: float = DEFAULT_SIZE_INDEX  # power: q in dN/dr ~ r^-q
    # the SI values of the Hill units (units.PhysicalScale.to_dict()), None for a ring given in
    # Hill units; set by the physical front end (physical.py), read by analyze --units si
    scale: dict | None = None
    slab_thickness: float = DEFAULT_SLAB_THICKNESS  # full thickness of the initial slab, in r_p
    max_filling: float = DEFAULT_MAX_FILLING  # largest volume filling factor of that slab
    v_init: float = DEFAULT_V_INIT  # initial peculiar components uniform in [-v_init, v_init]
    q_init_min: float = DEFAULT_Q_INIT_MIN  # initial velocities are raised until Q >= this
    orbits: float = DEFAULT_ORBITS  # target end of the run
    sample_every: float = DEFAULT_SAMPLE_EVERY
    snapshot_every: float = DEFAULT_SNAPSHOT_EVERY
    checkpoint_every: float = DEFAULT_CHECKPOINT_EVERY
    derived: str = field(init=False, default="")
    tau_requested: float | None = field(init=False, default=None)

    def __post_init__(self):
        for name in _RULES:
            if name not in _SET:
                object.__setattr__(self, name, _check(name, getattr(self, name)))
        self._check_sizes()
        r_p = units.particle_radius(self.rh_ratio)
        if not (_positive_finite(r_p) and _positive_finite(_or_inf(lambda: math.pi * r_p**3))):
            raise ConfigError(
                f"rh_ratio = {self.rh_ratio:.6g} gives a particle radius r_p = {r_p:.3g} r_h "
                "whose area and volume float64 cannot hold; give a value near 1."
            )
        for name, value in self._resolve().items():
            object.__setattr__(self, name, value)
        self._check_derived()
        if self.v_init == 0 and self.q_init_min > 0:
            raise ConfigError(
                f"v_init = 0 cannot be raised to q_init_min = {self.q_init_min}; "
                "give v_init > 0 or set q_init_min = 0."
            )
        _check_method(self.gravity, self.gravity_precision, self.integrator)
        problem = solver_class(self.gravity, self.gravity_precision).config_problem(
            self, INTEGRATORS[self.integrator])
        if problem:
            raise ConfigError(problem)
        COLLISION_LAWS[self.restitution].from_config(self)  # the law's keys it needs (ConfigError)
        self._check_far_every()
        diameter = 2.0 * self.r_p
        if min(self.lx, self.ly) < MIN_BOX_DIAMETERS * diameter:
            raise ConfigError(
                f"The box (lx = {self.lx:.6g}, ly = {self.ly:.6g}) must be at least "
                f"{MIN_BOX_DIAMETERS} particle diameters ({MIN_BOX_DIAMETERS * diameter:.6g} r_h)"
                " on each side."
            )
        phi = self.filling_factor
        if phi > self.max_filling:
            raise ConfigError(
                f"The initial slab would be too full: filling factor {phi:.4g} > max_filling = "
                f"{self.max_filling:.4g} (tau = {self.tau:.4g}, slab_thickness = "
                f"{self.slab_thickness:.4g}); raise slab_thickness to at least "
                f"{self.slab_thickness * phi / self.max_filling:.4g} or lower tau."
            )
        self._check_times()
        lo, hi = RH_RATIO_SENSIBLE
        if not lo <= self.rh_ratio <= hi:
            warnings.warn(
                f"rh_ratio = {self.rh_ratio:.6g} is outside {lo:g}-{hi:g}, the physically "
                "sensible range (Saturn's rings by Eq. 6: below it the Hill sphere lies inside "
                "the particles, above it, beyond the A ring, self-gravity binds aggregates that "
                "hard spheres model badly; docs/validation/input_bounds.md).",
                RingboxWarning, stacklevel=3)

    def _check_far_every(self) -> None:
        """far_every > 1 needs an integrator that splits the gravity, a solver with gravity, and
        a near sphere the cell search can hold (a third of the box's shorter side)."""
        if self.far_every == 1:
            return
        integrator = INTEGRATORS[self.integrator]
        if not integrator.takes_far_every:
            raise ConfigError(f"far_every = {self.far_every} splits SEI's step (integrator = "
                              f"sei), not integrator = {self.integrator}; set far_every = 1.")
        if not solver_class(self.gravity, self.gravity_precision).active:
            raise ConfigError(f"far_every = {self.far_every} splits the self-gravity, and "
                              f"gravity = {self.gravity} has none; set far_every = 1.")
        most = min(self.lx, self.ly) / 3.0
        if self.near_radius > most:
            raise ConfigError(f"near_radius = {self.near_radius:.6g} r_h must be at most a third "
                              f"of the box's shorter side ({most:.6g} r_h) with far_every = "
                              f"{self.far_every}; lower it or enlarge the box.")

    def _check_sizes(self) -> None:
        """The size keys agree with each other; the scale, if any, is a PhysicalScale's dict
        and gives this rh_ratio."""
        if self.size_distribution == "equal" and self.size_ratio != 1.0:
            raise ConfigError(
                f"size_ratio = {self.size_ratio:.6g} needs size_distribution = power (with "
                "equal sizes every particle has radius r_p); set it, or leave size_ratio out."
            )
        if self.scale is None:
            return
        scale = units.PhysicalScale.from_dict(self.scale)  # ConfigError when malformed
        object.__setattr__(self, "scale", scale.to_dict())
        if not math.isclose(scale.rh_ratio, self.rh_ratio, rel_tol=1e-9):
            raise ConfigError(
                f"rh_ratio = {self.rh_ratio:.6g} disagrees with the physical scale's "
                f"{scale.rh_ratio:.6g} (Eq. 6 from its a0, density and planet); leave rh_ratio "
                "out of a ring given in SI."
            )

    def _check_derived(self) -> None:
        """Every derived quantity finite and in range (none overflowed or underflowed)."""
        given = (f"n = {shown(self.n)}, tau = {self.tau:.6g}, lx = {self.lx:.6g}, ly = "
                 f"{self.ly:.6g}, rh_ratio = {self.rh_ratio:.6g}")
        for name in ("tau", "lx", "ly"):
            if not _positive_finite(getattr(self, name)):
                raise ConfigError(f"The derived {name} of {given} is not a positive finite "
                                  "number; give values nearer each other's scale.")
        if not 1 <= self.n <= MAX_N:
            raise ConfigError(f"{given} makes n = {shown(self.n)} particles, outside [1, 2**53].")
        for name, value in (("the box area lx ly", _or_inf(lambda: self.area)),
                            ("the surface density", _or_inf(lambda: self.sigma)),
                            ("the initial filling factor", _or_inf(lambda: self.filling_factor))):
            if not _positive_finite(value):
                raise ConfigError(f"{given} and slab_thickness = {self.slab_thickness:.6g} make "
                                  f"{name} {value:.3g}, which float64 cannot hold.")

    def _check_times(self) -> None:
        """Cadences distinguishable at the run's end; a number of steps that can end."""
        for name in _CADENCES:
            every = getattr(self, name)
            shortest = cadence.min_every(self.orbits)
            if every < shortest:
                raise ConfigError(
                    f"{name} = {every:.6g} orbits is too short for a run of {self.orbits:.6g} "
                    f"orbits: it must be at least {shortest:.3g} ({cadence.MIN_SPACING_SLACKS} "
                    "times the cadence slack at the end; at most 1e7 events a run)."
                )
        key = INTEGRATORS[self.integrator].step_bound_key
        steps = self.orbits * units.T_ORBIT / getattr(self, key)
        if steps > MAX_STEPS:
            raise ConfigError(
                f"{key} = {getattr(self, key):.6g} makes a run of {self.orbits:.6g} orbits "
                f"take at least {steps:.3g} steps, more than {MAX_STEPS:.0e}; raise {key} "
                "or run fewer orbits."
            )

    def _resolve(self) -> dict:
        raw = {k: getattr(self, k) for k in _SET}
        nones = {k for k, v in raw.items() if v is None}
        given = {k: _check(k, v) for k, v in raw.items() if v is not None and v is not UNSET}
        if len(given) == 4:
            raise ConfigError(
                f"Over-determined: n = {given['n']}, tau = {given['tau']}, lx = {given['lx']} and "
                f"ly = {given['ly']} are all given; leave one of them out, since "
                "tau = n pi r_p^2 / (lx ly)."
            )
        try:
            return self._derive(given, nones)
        except (OverflowError, ZeroDivisionError):  # float64 cannot hold a derived value
            text = ", ".join(f"{k} = {shown(v)}" for k, v in given.items())
            raise ConfigError(
                f"The quantities derived from {text or 'the defaults'} and rh_ratio = "
                f"{self.rh_ratio:.6g} overflow float64; give values nearer each other's scale."
            ) from None

    def _derive(self, given: dict, nones: set) -> dict:
        area_p = math.pi * self.r_p**2 * self.size_moment(2)  # a particle's mean area
        if "n" in given and "tau" in given:
            n, tau = given["n"], given["tau"]
            if "lx" in given:
                lx, derived = given["lx"], "ly"
                ly = n * area_p / (tau * lx)
            elif "ly" in given:
                ly, derived = given["ly"], "lx"
                lx = n * area_p / (tau * ly)
            else:
                lx = ly = math.sqrt(n * area_p / tau)
                derived = "box"
            return dict(n=n, tau=tau, lx=lx, ly=ly, derived=derived, tau_requested=tau)

        sides = sorted(nones & {"lx", "ly"})
        if sides:
            raise ConfigError(
                f"Under-determined: {' and '.join(s + ' = None' for s in sides)} can be derived "
                "only when both n and tau are given."
            )
        if {"n", "tau"} <= nones:
            raise ConfigError("Under-determined: n = None and tau = None; give one of them.")
        if "tau" in nones and "n" not in given:
            raise ConfigError("Under-determined: tau = None can be derived only from n, "
                              "which is not given.")
        lx = given.get("lx", given.get("ly", DEFAULT_BOX))
        ly = given.get("ly", lx)
        if "n" in given:
            n = given["n"]
            tau = units.optical_depth(n, lx, ly, self.rh_ratio) * self.size_moment(2)
            return dict(n=n, tau=tau, lx=lx, ly=ly, derived="tau", tau_requested=None)
        tau_requested = given.get("tau", DEFAULT_TAU)
        n_real = units.n_for_tau(tau_requested, lx, ly, self.rh_ratio) / self.size_moment(2)
        if not n_real <= MAX_N:  # also NaN and inf
            raise ConfigError(
                f"tau = {tau_requested:.6g} in a {lx:.6g} x {ly:.6g} box with rh_ratio = "
                f"{self.rh_ratio:.6g} needs n = {n_real:.3g} particles, more than 2**53."
            )
        n = max(1, round(n_real))
        tau = units.optical_depth(n, lx, ly, self.rh_ratio) * self.size_moment(2)
        return dict(n=n, tau=tau, lx=lx, ly=ly, derived="n", tau_requested=tau_requested)

    # --- derived quantities -------------------------------------------------------------------

    @property
    def r_p(self) -> float:
        """The particle radius, r_h; with a size distribution the largest (r_max), whose mass
        is units.MASS (sizes.py)."""
        return float(units.particle_radius(self.rh_ratio))

    @property
    def r_min(self) -> float:
        """The smallest particle radius, r_h (r_p for equal sizes)."""
        return self.r_p / self.size_ratio

    @property
    def sizes(self):
        """The size distribution (sizes.py) this config selects."""
        return make_distribution(self)

    def size_moment(self, k: float) -> float:
        """The mean of (r / r_p)^k over the size distribution (1 for equal sizes): tau and
        the filling factor use k = 2 and 3, the surface density k = 3."""
        return self.sizes.moment(k)

    @property
    def mass(self) -> float:
        return units.MASS

    @property
    def area(self) -> float:
        return self.lx * self.ly

    @property
    def sigma(self) -> float:
        """Surface density, the expected sum of masses over the area (Hill units)."""
        return float(units.surface_density(self.n, self.lx, self.ly)) * self.size_moment(3)

    @property
    def filling_factor(self) -> float:
        """Volume filling factor of the initial slab."""
        volume = self.area * self.slab_thickness * self.r_p
        return self.n * (4.0 / 3.0 * math.pi * self.r_p**3) * self.size_moment(3) / volume

    # --- conversions --------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """The full resolved configuration (JSON-able), derived and tau_requested included."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def inputs(self) -> dict:
        """The user-facing inputs that resolve to this config: all but the derived quantity."""
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.init}
        if self.derived == "n":
            d["tau"] = self.tau_requested
        for name in ("lx", "ly") if self.derived == "box" else (self.derived,):
            del d[name]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> RingConfig:
        """Inverse of ``to_dict``; also accepts a dict of inputs only (no ``derived`` key)."""
        if not isinstance(d, Mapping):
            raise ConfigError(f"A config must be a mapping of keys to values, got {shown(d)}.")
        _reject_unknown(d, [f.name for f in fields(cls)])
        d = dict(d)
        derived = d.pop("derived", "")
        tau_requested = d.pop("tau_requested", None)
        if derived not in (*DERIVED_CHOICES, ""):
            raise ConfigError(f"derived must be one of {', '.join(DERIVED_CHOICES)}; "
                              f"got {derived!r}.")
        if derived == "n":
            d["tau"] = tau_requested
        for name in ("lx", "ly") if derived == "box" else (derived,) if derived else ():
            d.pop(name, None)
        return cls(**d)

    def to_toml(self) -> str:
        """The inputs as TOML (the derived quantity is left out, so it is derived again)."""
        return tomli_w.dumps({k: v for k, v in self.inputs().items() if v is not None})

    @classmethod
    def from_toml(cls, source: str | os.PathLike) -> RingConfig:
        """Read TOML text, or a file when given a path (a str without '=' or a newline)."""
        if not isinstance(source, str | os.PathLike):
            raise ConfigError(f"from_toml takes TOML text or a path, got {shown(source)}.")
        is_path = isinstance(source, os.PathLike) or (
            source.strip() and "=" not in source and "\n" not in source
        )
        text = read_config_text(source) if is_path else source
        where = f"The config file '{os.fspath(source)}'" if is_path else "The config"
        d = parse_toml(text, where)
        _reject_unknown(d, [*(f.name for f in fields(cls) if f.init), PHYSICAL_TABLE])
        return cls(**expand_physical(d))

    def replace(self, **changes) -> RingConfig:
        """A new config from this one's inputs with ``changes`` applied, then resolved again.

        Whatever was derived is derived again (a new tau for a config whose n was derived gives a
        new n). Only when the changes supply the missing member of (n, tau, lx, ly) is an input
        freed instead: a new n frees tau, a new tau frees n, new n and tau free the box sides not
        given, and a new side alone frees n. Pass None to free one yourself.
        """
        _reject_unknown(changes, [f.name for f in fields(self) if f.init])
        d = self.inputs()
        d.update(changes)
        if all(d.get(k) is not None for k in _SET):
            if "n" in changes and "tau" not in changes:
                drop = ["tau"]
            elif "tau" in changes and "n" not in changes:
                drop = ["n"]
            elif "n" in changes:
                drop = [s for s in ("lx", "ly") if s not in changes]
            else:
                drop = ["n"]
            for name in drop:
                d.pop(name)
        return RingConfig(**d)


_FILE_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
               (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a pipe"),
               (stat.S_ISSOCK, "a socket"))


def read_config_text(path: str | os.PathLike) -> str:
    """The text of a config file: ConfigError, before anything is read, unless it is a regular
    file of at most MAX_CONFIG_BYTES (``ringbox run /dev/zero`` would read until memory ran
    out; a pipe would wait for a writer)."""
    name = os.fspath(path)
    try:
        # non-blocking: opening a pipe returns at once; fstat of the open file has no race
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise ConfigError(f"The config file '{name}' does not exist.") from None
    except (OSError, ValueError) as e:  # ValueError: a NUL in the name
        reason = getattr(e, "strerror", None) or e
        raise ConfigError(f"Cannot read the config file '{name}': {reason}.") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            kind = next((k for test, k in _FILE_KINDS if test(info.st_mode)), "not a file")
            raise ConfigError(f"The config file '{name}' is {kind}, not a TOML file.")
        if info.st_size > MAX_CONFIG_BYTES:
            raise ConfigError(f"The config file '{name}' has {info.st_size} bytes, more than "
                              f"the {MAX_CONFIG_BYTES} a config file may have.")
        data = b""
        while len(data) <= MAX_CONFIG_BYTES:  # bounded, should it grow meanwhile
            chunk = os.read(fd, MAX_CONFIG_BYTES + 1 - len(data))
            if not chunk:
                break
            data += chunk
    except OSError as e:
        raise ConfigError(f"Cannot read the config file '{name}': {e.strerror or e}.") from None
    finally:
        os.close(fd)
    if len(data) > MAX_CONFIG_BYTES:
        raise ConfigError(f"The config file '{name}' has more than the {MAX_CONFIG_BYTES} bytes "
                          "a config file may have.")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"The config file '{name}' is not UTF-8 text.") from None


def parse_toml(text: str, where: str = "The config") -> dict:
    """TOML text as a dict, or ConfigError (``where`` names the source in the message)."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{where} is not valid TOML: {e}.") from None
    except RecursionError:  # arrays or tables nested a thousand deep
        raise ConfigError(f"{where} is not valid TOML: it nests too deeply.") from None


def _compatible(solver, integrator) -> bool:
    return solver is not None and (solver.jerk_in_precision or not integrator.uses_jerk)


def _check_method(gravity: str, precision: str, integrator: str) -> None:
    """ConfigError unless a registered solver does (gravity, precision) for this integrator."""
    if _compatible(solver_class(gravity, precision), INTEGRATORS[integrator]):
        return
    ok = [f"gravity = {s.gravity} with integrator = {i.name}"
          for s in GRAVITY_SOLVERS.values() if s.precision == precision
          for i in INTEGRATORS.values() if _compatible(s, i)]
    raise ConfigError(
        f"gravity_precision = {precision} is implemented for {' or '.join(ok) or 'nothing'} "
        f"only (got gravity = {gravity}, integrator = {integrator}); use float64."
    )


PHYSICAL_TABLE = "physical"  # the config file's table of a ring given in SI (physical.py)


def expand_physical(d: Mapping) -> dict:
    """RingConfig inputs from ``d``, whose ``physical`` entry, if any, is a ring in SI
    (physical.PhysicalRing's keys): that entry becomes its Hill-unit inputs, the scale among
    them. A key that the table sets and ``d`` also gives is a ConfigError (two values of one
    quantity)."""
    d = dict(d)
    table = d.pop(PHYSICAL_TABLE, None)
    if table is None:
        return d
    from .physical import PhysicalRing  # it imports this module

    ring = PhysicalRing.from_mapping(table).config_inputs()
    both = [k for k in ring if k in d]
    if both:
        raise ConfigError(
            f"{', '.join(both)} {'is' if len(both) == 1 else 'are'} given both in the "
            f"[{PHYSICAL_TABLE}] table (in SI) and in Hill units; give "
            f"{'it' if len(both) == 1 else 'them'} one way."
        )
    return {**d, **ring}


def _reject_unknown(d, valid):
    unknown = [k for k in d if k not in valid]
    if unknown:
        raise ConfigError(
            f"Unknown config key{'s' if len(unknown) > 1 else ''} "
            f"{', '.join(repr(k) for k in unknown)}; valid keys are {', '.join(valid)}."
        )
