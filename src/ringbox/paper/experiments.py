"""The paper's experiments as data (Daisaka & Ida 1999): runs, durations, what is measured, and
the paper's values to compare with (``ringbox.paper.reference``, the paper's values as data).

An ``Experiment`` is a list of ``RunSpec`` (a run file name and the RingConfig inputs that make
it, pinned: a file with another config is never mixed in), the ``summary.summarize`` keys it
compares (``Reference`` values per run), the start of the equilibrium averages, and the checks
of what the paper states in words (trends), computed from the runs' summaries. ``get(name)``
builds one; ``--quick`` variants keep every row but run fewer orbits with fewer particles (the
box shrunk to keep tau), so a whole report fits a CI box; their numbers are not the paper's.

Nothing here runs or reads a simulation: ``sweep`` runs the files, ``reproduce`` measures them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from ..core import units
from ..core.config import MAX_N, ConfigError, RingConfig, _integer, shown
from .reference import paper_values, table

# --quick: every run this many orbits (tables 3 and 4: QUICK_ORBITS_LARGE) with its particle
# number scaled by QUICK_AREA (the box by sqrt(QUICK_AREA), so tau is kept). Chosen so that a
# quick report costs about a minute or two of one core per experiment (s/orbit ~ N^2, see
# COST_*); quick numbers only exercise the machinery and the report.
QUICK_ORBITS = 2.0
QUICK_ORBITS_LARGE = 1.0
QUICK_AREA = 0.25
QUICK_AREA_LARGE = 1.0 / 16.0  # tables 3 and 4 (N up to 42780)
QUICK_MIN_N = 50

# Cost model for the docs' estimates: direct gravity makes a step O(N^2) (the steps per orbit,
# 2800-5400 in Tables 1 and 2, vary less), so s/orbit = COST_S_PER_ORBIT (N / COST_N)^2.
# Measured: Table 1's tau 0.4 run (N 1600, 20 orbits, 5350 steps/orbit, one numba thread, two
# runs at once beside other work on the 2-core development machine) took 1286.6 s
# (runs/validation/table1/tau0.4.wall, written by validation/table1.py): 64.3 s/orbit.
COST_N = 1600
COST_S_PER_ORBIT = 64.3

# Trend checks (the paper's statements, Sec. 3.1); the bounds are read off the paper's own
# Table 1, whose Q = vx_rms / (3.36 G Sigma) is 1.68-1.96 for tau 0.3-0.6.
WAKE_TAU_MIN = 0.4  # wakes form from here on at epsilon 0.5, r_h/2r_p 0.82 (Fig. 2a)
Q_BAND = (1.5, 2.5)  # "follows the line Q = 2"
EPS_MIN_NEAR = 0.6  # Table 2: vx_rms is smallest near epsilon 0.6 ...
EPS_MIN_TOL = 0.1  # ... give or take one row
PEAK_PERIOD = 0.6  # t_K, Fig. 6: the structured case's vx_rms oscillation
PEAK_BAND = (0.45, 0.8)  # t_K: "near 0.6"
FIG7_SPREAD = 1.3  # Fig. 7 a-c: the period "depends little": largest / smallest below this
# Fig. 13's wakes lean from the azimuth; the paper gives no angle. The band only says "inclined,
# not azimuthal and not radial" (Salo 1995 and later work find 15-30 deg in such rings).
PITCH_BAND = (5.0, 45.0)  # degrees from the azimuthal direction

PAPER = "Daisaka & Ida (1999)"


def _g(v) -> str:
    """A number for a check's 'from' column (4 significant digits), '—' for None."""
    return "—" if v is None else f"{v:.4g}"


@dataclass(frozen=True)
class Reference:
    """A paper value of one quantity of one run, with Salo (1995)'s where the paper gives it.
    ``err`` None: the paper gives no error (e.g. "~25")."""

    value: float | None
    err: float | None = None
    salo: float | None = None
    salo_err: float | None = None
    source: str = ""


@dataclass(frozen=True)
class RunSpec:
    name: str  # the run file is DIR/<name>.h5 (the first seed's; see ``files``)
    inputs: dict  # RingConfig(**inputs): the pinned configuration
    params: dict  # what tells this row from the others (results.json "params")
    paper: dict = field(default_factory=dict)  # summary key -> Reference
    # the row is the ensemble of this many runs, seeds inputs["seed"], +1, ...: its values are
    # the means over the seeds, their errors the seeds' spread (summary.ensemble_summary)
    seeds: int = 1

    @property
    def config(self) -> RingConfig:
        return RingConfig(**self.inputs)

    def files(self) -> list[tuple[str, dict]]:
        """(file name stem, inputs) of each seed's run: the first seed's file is <name>.h5,
        the k-th's <name>_seed<s>.h5, s its seed."""
        first = int(self.inputs.get("seed", RingConfig.seed))
        out = [(self.name, self.inputs)]
        for seed in range(first + 1, first + self.seeds):
            out.append((f"{self.name}_seed{seed}", dict(self.inputs, seed=seed)))
        return out


@dataclass(frozen=True)
class Check:
    statement: str  # what the paper says, as a test
    holds: bool | None  # None: cannot be decided from these runs
    value: str  # the numbers it was decided on


@dataclass(frozen=True)
class Experiment:
    name: str
    title: str
    runs: tuple[RunSpec, ...]
    quantities: tuple[str, ...]  # summary keys compared with the paper
    x: str  # the parameter the rows vary (axis of the comparison figures)
    t_min_orbits: float | None = None  # start of the averages; None: MSER relaxation time
    # with t_min_orbits None: the averages never start before this (the structured runs'
    # settling time), however early MSER finds the relaxation
    t_min_floor_orbits: float | None = None
    quick: bool = False
    checks: Callable[[Experiment, dict], list[Check]] | None = None
    notes: tuple[str, ...] = ()
    command: str = ""  # the options that made it, after 'ringbox reproduce NAME'
    method: str = ""  # the method's name in the default directory (with_method); "": default

    def run(self, name: str) -> RunSpec:
        return next(r for r in self.runs if r.name == name)

    def files(self) -> list[tuple[str, RunSpec, dict]]:
        """(file name stem, row, inputs) of every run file, the seeds of a row together."""
        return [(stem, r, inputs) for r in self.runs for stem, inputs in r.files()]

    def row_of(self, stem: str) -> RunSpec:
        """The row a run file (by its name stem) belongs to."""
        return next(r for s, r, _ in self.files() if s == stem)

    def cost_s(self) -> float:
        """Estimated seconds of one core for every run (the COST_* model)."""
        return sum(cost_per_orbit(r.config.n) * r.config.orbits * r.seeds for r in self.runs)


def cost_per_orbit(n: int) -> float:
    return COST_S_PER_ORBIT * (n / COST_N) ** 2


def _quick(inputs: dict, orbits: float, area: float) -> dict:
    """The same run, shorter and smaller: n scaled by ``area``, the box by sqrt(area)."""
    cfg = RingConfig(**inputs)
    n = max(QUICK_MIN_N, round(cfg.n * area))
    scale = math.sqrt(n / cfg.n)
    out = dict(inputs, n=n, lx=cfg.lx * scale, ly=cfg.ly * scale, orbits=min(orbits, cfg.orbits))
    out.pop("tau", None)
    return out


def _quickened(exp: Experiment, orbits: float, area: float, scaled: str = "") -> Experiment:
    runs = tuple(replace(r, inputs=_quick(r.inputs, orbits, area)) for r in exp.runs)
    t_min = None if exp.t_min_orbits is None else min(exp.t_min_orbits, orbits / 2)
    floor = None if exp.t_min_floor_orbits is None else min(exp.t_min_floor_orbits, orbits / 2)
    scaled = scaled or f"N x {area:g} (box sides x {math.sqrt(area):.3g}, tau kept)"
    return replace(exp, runs=runs, quick=True, t_min_orbits=t_min, t_min_floor_orbits=floor,
                   notes=(f"QUICK: every run {orbits:g} orbit{'s' * (orbits != 1)} with "
                          f"{scaled}; the numbers test "
                          "the machinery and the report, not the paper.",) + exp.notes)


def _ref(row: dict, key: str, err: str | None, source: str, salo: str | None = None,
         salo_err: str | None = None) -> Reference:
    return Reference(value=row[key], err=row[err] if err else None,
                     salo=row.get(salo) if salo else None,
                     salo_err=row.get(salo_err) if salo_err else None, source=source)


# --- Table 1: vx_rms against tau ----------------------------------------------------------------

# run lengths as the committed runs were made: the tau 0.5 and 0.6 rows got 10 orbits (the
# machine time of one session); each is resumable to more (`ringbox resume RUN --orbits 20`)
TABLE1_ORBITS = {0.1: 40.0, 0.2: 30.0, 0.3: 25.0, 0.4: 20.0, 0.5: 10.0, 0.6: 10.0}
TABLE1_BOX = 68.3  # r_h: L = 112 m at r_h/2r_p = 0.82
TABLE1_FIXED = dict(lx=TABLE1_BOX, ly=TABLE1_BOX, epsilon=0.5, rh_ratio=0.82, seed=1,
                    snapshot_every=1.0, checkpoint_every=0.5)
STEP_STUDY_TAUS = (0.1, 0.4)  # the rows also run with alpha, eta_coll and dt_max halved


def table1(*, step_study: bool = False) -> Experiment:
    runs = []
    for row in table("table1_vs_tau"):
        tau, n = row["tau"], int(row["N"])
        ref = {"vx_rms": _ref(row, "vx_rms", "vx_err", "Table 1", "salo1995_vx_rms",
                              "salo1995_err")}
        inputs = dict(TABLE1_FIXED, n=n, orbits=TABLE1_ORBITS[tau])
        runs.append(RunSpec(f"tau{tau:.1f}", inputs, {"tau": tau, "n": n}, ref))
        if step_study and tau in STEP_STUDY_TAUS:
            d = RingConfig(**inputs)
            halved = dict(inputs, alpha=d.alpha / 2, eta_coll=d.eta_coll / 2, dt_max=d.dt_max / 2)
            runs.append(RunSpec(f"tau{tau:.1f}_halved", halved,
                                {"tau": tau, "n": n, "numerics": "halved"}, ref))
    notes = ["N = 400 tau / 0.1 in a 68.3 r_h square (the paper's); tau is derived from N.",
             "Equilibrium: mean of vx_rms(t) after the MSER relaxation time (one-orbit batches) "
             "(ringbox.analysis.relaxation_time); the error is the fluctuation (std), as the "
             "paper's error bars."]
    if step_study:
        notes.append("Step-size study: the rows tau 0.1 and 0.4 again with alpha, eta_coll and "
                     "dt_max all halved (runs *_halved); the defaults pass when the change of "
                     "the mean is below the fluctuation.")
    return Experiment("table1", "Table 1: equilibrium vx_rms against tau (epsilon 0.5, "
                      "r_h/2r_p 0.82, L 68.3 r_h)", tuple(runs), ("vx_rms",), "tau",
                      checks=_table1_checks, notes=tuple(notes),
                      command="--step-study" if step_study else "")


def _q(summary: dict) -> float:
    return units.toomre_q(summary["vx_rms"], units.surface_density(summary["n"], summary["lx"],
                                                                   summary["ly"]))


def _default_rows(exp: Experiment, summaries: dict) -> list[tuple[RunSpec, dict]]:
    """(run, summary) of the rows with the default numerics, in table order."""
    return [(r, summaries[r.name]) for r in exp.runs if "numerics" not in r.params
            and summaries.get(r.name, {}).get("vx_rms") is not None]


def _table1_checks(exp: Experiment, summaries: dict) -> list[Check]:
    rows = _default_rows(exp, summaries)
    vx = [s["vx_rms"] for _, s in rows]
    taus = [r.params["tau"] for r, _ in rows]
    grows = all(b > a for a, b in zip(vx, vx[1:], strict=False))
    out = [Check("vx_rms grows with tau (Fig. 3a)", grows if len(vx) > 1 else None,
                 ", ".join(f"{t:g}: {v:.3f}" for t, v in zip(taus, vx, strict=True)))]
    wakes = [(r.params["tau"], _q(s)) for r, s in rows if r.params["tau"] >= WAKE_TAU_MIN]
    lo, hi = Q_BAND
    out.append(Check(f"once wakes form (tau >= {WAKE_TAU_MIN:g}) vx_rms follows Q ~ 2 "
                     f"({lo:g} <= Q <= {hi:g}; Fig. 3a)",
                     all(lo <= q <= hi for _, q in wakes) if wakes else None,
                     ", ".join(f"tau {t:g}: Q {q:.2f}" for t, q in wakes)))
    for tau in STEP_STUDY_TAUS:
        d = summaries.get(f"tau{tau:.1f}")
        h = summaries.get(f"tau{tau:.1f}_halved")
        if d and h and d.get("vx_rms") is not None and h.get("vx_rms") is not None:
            change = h["vx_rms"] - d["vx_rms"]
            out.append(Check(f"step-size study, tau {tau:g}: halving alpha, eta_coll and dt_max "
                             "changes vx_rms by less than its fluctuation",
                             abs(change) < d["vx_rms_fluct"],
                             f"{d['vx_rms']:.3f} -> {h['vx_rms']:.3f} (change {change:+.3f}, "
                             f"fluctuation {d['vx_rms_fluct']:.3f})"))
    return out


# --- Table 2: vx_rms against epsilon ------------------------------------------------------------

TABLE2_FIXED = dict(n=1600, lx=TABLE1_BOX, ly=TABLE1_BOX, rh_ratio=0.82, seed=1,
                    snapshot_every=1.0, checkpoint_every=0.5)
# as made: eps 0.5 is Table 1's 20-orbit tau 0.4 run, 0.6 ran 20 orbits, 0.7 30 (it relaxes slowly:
# its 2-orbit means fall from 5.1 to 3.8 until orbit ~16), the other rows
# 10 (one session's machine time; the relaxation takes 1-3 orbits)
TABLE2_ORBITS = {0.1: 10.0, 0.2: 10.0, 0.3: 10.0, 0.4: 10.0, 0.5: 20.0, 0.6: 20.0, 0.7: 30.0}


def table2() -> Experiment:
    runs = []
    for row in table("table2_vs_epsilon"):
        eps = row["epsilon"]
        ref = {"vx_rms": _ref(row, "vx_rms", "vx_err", "Table 2", "salo1995_vx_rms",
                              "salo1995_err")}
        runs.append(RunSpec(f"eps{eps:.1f}", dict(TABLE2_FIXED, epsilon=eps,
                                                 orbits=TABLE2_ORBITS[eps]),
                            {"epsilon": eps, "n": 1600}, ref))
    notes = ("tau 0.4 as N = 1600 in a 68.3 r_h square; eps0.5 is the very run of Table 1's "
             "tau 0.4 row (same config: link or copy tau0.4.h5 to eps0.5.h5 to reuse it).",
             "Equilibrium as in Table 1 (MSER relaxation time over one-orbit batches, fluctuation "
             "as the error).")
    return Experiment("table2", "Table 2: equilibrium vx_rms against epsilon (tau 0.4, "
                      "r_h/2r_p 0.82, L 68.3 r_h)", tuple(runs), ("vx_rms",), "epsilon",
                      checks=_table2_checks, notes=notes)


def _outward(values: list[float], flucts: list[float]) -> bool:
    """Each step away from the first value grows, or falls by less than the combined
    fluctuation of the two rows (no significant decrease)."""
    return all(b >= a - math.hypot(fa, fb) for a, b, fa, fb in
               zip(values, values[1:], flucts, flucts[1:], strict=False))


def _table2_checks(exp: Experiment, summaries: dict) -> list[Check]:
    rows = _default_rows(exp, summaries)
    if len(rows) < 3:
        return [Check("vx_rms is smallest near epsilon 0.6 (Fig. 3b)", None, "too few rows")]
    eps = [r.params["epsilon"] for r, _ in rows]
    vx = [s["vx_rms"] for _, s in rows]
    fl = [s["vx_rms_fluct"] or 0.0 for _, s in rows]
    i = min(range(len(vx)), key=vx.__getitem__)
    text = ", ".join(f"{e:g}: {v:.3f} +- {f:.3f}" for e, v, f in zip(eps, vx, fl, strict=True))
    low, high = list(range(i, -1, -1)), list(range(i, len(vx)))
    return [
        Check(f"for tau 0.4, vx_rms is smallest near epsilon {EPS_MIN_NEAR:g} "
              f"(+- {EPS_MIN_TOL:g}; Fig. 3b)",
              abs(eps[i] - EPS_MIN_NEAR) <= EPS_MIN_TOL + 1e-9, f"smallest at {eps[i]:g}; {text}"),
        Check("below that epsilon, vx_rms grows as epsilon falls (no step down by more than "
              "the rows' combined fluctuation)",
              _outward([vx[j] for j in low], [fl[j] for j in low]) if len(low) > 1 else None,
              ", ".join(f"{eps[j]:g}: {vx[j]:.3f}" for j in low)),
        Check("above it, vx_rms grows as epsilon rises (same test)",
              _outward([vx[j] for j in high], [fl[j] for j in high]) if len(high) > 1 else None,
              ", ".join(f"{eps[j]:g}: {vx[j]:.3f}" for j in high)),
        Check("every other row's vx_rms is above the smallest", all(
            v > vx[i] for j, v in enumerate(vx) if j != i), f"smallest {vx[i]:.3f}"),
    ]


# --- Table 3: vx_rms against N (box size) at tau 1.2 -------------------------------------------

STRUCTURED = dict(epsilon=0.4, rh_ratio=0.675, seed=1)
# Table 3's runs: tau 1.2 exactly (the paper's sides are rounded: tau 1.176-1.206 with them), the
# azimuthal side the paper's and the radial one derived (square boxes stay square); as long as
# the paper shows its N 5052 run (30 t_K, Figs. 8d, e), averaged from the MSER relaxation time
# but never before 5 t_K, after which the paper says the mean settles (Sec. 3.1).
TABLE3_TAU = 1.2
TABLE3_ORBITS = 30.0
STRUCTURED_SETTLING_ORBITS = 5.0
# Rows whose runs are cheap (at most this N: the paper's two square boxes) are ensembles of
# SEED_ENSEMBLE seeds; one run's own error of the mean understates the spread between seeds
# 1.6-4x at N 2460 and 5054 (docs/validation/table3_seeds.md).
SEED_ENSEMBLE_MAX_N = 5054
SEED_ENSEMBLE = 4


def _seeds(n: int) -> int:
    """How many seeds a row of N particles runs (Tables 3 and 4, Fig. 4)."""
    return SEED_ENSEMBLE if n <= SEED_ENSEMBLE_MAX_N else 1


def table3() -> Experiment:
    runs = []
    for row in table("table3_vs_N"):
        n = int(row["N"])
        side = {} if row["Lx"] == row["Ly"] else {"ly": float(row["Ly"])}
        inputs = dict(STRUCTURED, n=n, tau=TABLE3_TAU, **side, orbits=TABLE3_ORBITS,
                      snapshot_every=1.0, checkpoint_every=0.25)
        runs.append(RunSpec(f"n{n}", inputs, {"n": n, "lx": row["Lx"], "ly": row["Ly"]},
                            {"vx_rms": _ref(row, "vx_rms", "vx_err", "Table 3")},
                            seeds=_seeds(n)))
    exp = Experiment("table3", "Table 3: vx_rms against N (tau 1.2, epsilon 0.4, r_h/2r_p "
                     "0.675)", tuple(runs), ("vx_rms",), "n",
                     t_min_floor_orbits=STRUCTURED_SETTLING_ORBITS, checks=_table3_checks)
    return replace(exp, notes=_cost_notes(exp))


def _table3_checks(exp: Experiment, summaries: dict) -> list[Check]:
    rows = _default_rows(exp, summaries)
    qs = [(r.params["n"], _q(s)) for r, s in rows]
    lo, hi = Q_BAND
    return [Check(f"the structured case keeps Q ~ 2 at every N ({lo:g} <= Q <= {hi:g})",
                  all(lo <= q <= hi for _, q in qs) if qs else None,
                  ", ".join(f"N {n}: Q {q:.2f}" for n, q in qs))]


def _cost_notes(exp: Experiment) -> tuple[str, ...]:
    lines = [f"Cost estimate of a full run on this machine (one core): s/orbit = "
             f"{COST_S_PER_ORBIT:g} (N / {COST_N})^2, from a measured run at N = {COST_N} "
             "(rough: the steps per orbit vary by a factor 2 between runs; the quick report's "
             "run table has measured s/orbit at smaller N):"]
    for r in exp.runs:
        cfg = r.config
        seeds = f" x {r.seeds} seeds" if r.seeds > 1 else ""
        lines.append(f"{r.name}: N = {cfg.n}, {cfg.orbits:g} orbits{seeds}, about "
                     f"{cost_per_orbit(cfg.n) * cfg.orbits * r.seeds / 3600:.2g} h")
    lines.append(f"All runs: about {exp.cost_s() / 3600:.2g} core-hours.")
    return (" ".join(lines[:1]), *(f"- {x}" for x in lines[1:]))


# --- Table 4: wavelengths ------------------------------------------------------------------------

TABLE4_ORBITS = 15.0  # the paper's Fig. 9 analyses t = 14.3 t_K of the tau 0.3 run
# Table 4's tau 1.2 row is the paper's N 42780 run, the one of Table 3: here that very run
# (table3()'s n42780: tau 1.2 exactly, 30 orbits), so one file serves both tables
TABLE4_FROM_TABLE3 = {1.2: "n42780"}
TABLE4_QUANTITIES = ("lambda_ob", "lambda_un", "lambda_un_local", "vx_rms", "local_vx_rms")


def table4() -> Experiment:
    t4 = paper_values()["table4_wavelengths"]
    rows = {r["tau"]: r for r in table("table4_wavelengths")}
    runs = []
    for key, size in t4["runs"].items():
        row = rows[float(key)]
        lx = float(size.get("Lx", size.get("L")))
        ly = float(size.get("Ly", size.get("L")))
        n = int(size["N"])
        ref = {
            "lambda_ob": Reference(row["lambda_ob"], None, source="Table 4 (approximate)"),
            "lambda_un": Reference(row["lambda_un_total"], None, source="Table 4"),
            "lambda_un_local": Reference(row["lambda_un_local"], None, source="Table 4"),
            "vx_rms": _ref(row, "vx_rms", "vx_err", "Table 4"),
            "local_vx_rms": _ref(row, "vx_local_rms", "vx_local_err", "Table 4"),
        }
        inputs = dict(STRUCTURED, n=n, lx=lx, ly=ly, orbits=TABLE4_ORBITS, snapshot_every=0.5,
                      checkpoint_every=0.25)
        if float(key) in TABLE4_FROM_TABLE3:
            inputs = table3().run(TABLE4_FROM_TABLE3[float(key)]).inputs
        runs.append(RunSpec(f"tau{float(key):.1f}", inputs, {"tau": float(key), "n": n}, ref,
                            seeds=_seeds(n)))
    exp = Experiment("table4", "Table 4: characteristic wavelengths (epsilon 0.4, r_h/2r_p "
                     "0.675)", tuple(runs), TABLE4_QUANTITIES, "tau",
                     t_min_floor_orbits=STRUCTURED_SETTLING_ORBITS,
                     checks=_table4_checks)
    return replace(exp, notes=("The paper gives lambda_ob as ~25 and ~50 and no errors for the "
                               "wavelengths: 'within' there uses ringbox's error alone.",
                               *_cost_notes(exp)))


def _table4_checks(exp: Experiment, summaries: dict) -> list[Check]:
    out = []
    for r in exp.runs:
        s = summaries.get(r.name) or {}
        ob, cr = s.get("lambda_ob"), s.get("lambda_cr")
        if r.paper["lambda_ob"].value is None:
            out.append(Check(f"{r.name}: no wake wavelength (Table 4)", ob is None, _g(ob)))
        else:
            un = s.get("lambda_un")
            ok = None if None in (ob, cr, un) else abs(ob / cr - 1) < abs(ob / un - 1)
            out.append(Check(f"{r.name}: lambda_ob is nearer lambda_cr than lambda_un "
                             "(Sec. 3.5)", ok,
                             f"lambda_ob {_g(ob)}, lambda_cr {_g(cr)}, lambda_un {_g(un)}"))
            pitch = s.get("pitch_angle_deg")
            lo, hi = PITCH_BAND
            out.append(Check(f"{r.name}: the wakes lean from the azimuth, {lo:g} < pitch < "
                             f"{hi:g} deg (Fig. 13; the paper gives no angle)",
                             None if pitch is None else lo < pitch < hi, f"pitch {_g(pitch)}"))
    return out


# --- Fig. 4: the unstructured / structured pair ------------------------------------------------

FIG4_PAPER_N = 5052
FIG4_BOXES = {0.3: 170.5, 1.2: 85.2}  # r_h, at the paper's N
FIG4_N = 2460  # the size made here (about 1 h per run at the paper's N on this machine)
# the paper's lengths: it analyses the tau 0.3 run at 14.3 t_K (Fig. 9) and shows the tau 1.2 one
# to 30 t_K (Figs. 8d, e)
FIG4_ORBITS = {0.3: 15.0, 1.2: 30.0}
# The smallest --n: the quick version's floor (QUICK_MIN_N); fewer particles leave the tau 1.2
# box under 6 diameters a side and too few neighbours for the bulk velocities (10 nearest)
# (docs/validation/input_bounds.md).
FIG4_MIN_N = QUICK_MIN_N


def fig4(*, n: int = FIG4_N) -> Experiment:
    n = _integer("--n", n)
    if not FIG4_MIN_N <= n <= MAX_N:
        raise ConfigError(f"--n must be a number of particles in [{FIG4_MIN_N}, 2**53], got "
                          f"{shown(n)}.")
    t3 = {int(r["N"]): r for r in table("table3_vs_N")}[5054]  # 85 x 85, the same tau 1.2 run
    t4 = {r["tau"]: r for r in table("table4_wavelengths")}[0.3]  # the same tau 0.3 run
    refs = {
        0.3: {"vx_rms": _ref(t4, "vx_rms", "vx_err", "Table 4 (N 5052, L 170.5)"),
              "local_vx_rms": _ref(t4, "vx_local_rms", "vx_local_err", "Table 4")},
        1.2: {"vx_rms": _ref(t3, "vx_rms", "vx_err", "Table 3 (N 5054, L 85)"),
              "spectrum_peak_period": Reference(PEAK_PERIOD, None, source="Fig. 6 (~0.6 t_K)")},
    }
    runs = []
    scale = math.sqrt(n / FIG4_PAPER_N)
    for tau, box in FIG4_BOXES.items():
        inputs = dict(STRUCTURED, n=n, lx=box * scale, ly=box * scale, orbits=FIG4_ORBITS[tau],
                      snapshot_every=0.1, checkpoint_every=0.25)
        runs.append(RunSpec(f"tau{tau:.1f}_n{n}", inputs, {"tau": tau, "n": n}, refs[tau],
                            seeds=_seeds(n)))
    notes = [f"The paper's boxes (N {FIG4_PAPER_N}: L 170.5 r_h at tau 0.3, 85.2 r_h at tau 1.2) "
             f"scaled to N = {n} keeping tau (L x sqrt(N / {FIG4_PAPER_N}) = "
             f"{FIG4_BOXES[0.3] * scale:.4g} and {FIG4_BOXES[1.2] * scale:.4g} r_h); the size is "
             f"the experiment's parameter (--n; the paper's is --n {FIG4_PAPER_N}, about "
             f"{cost_per_orbit(FIG4_PAPER_N) / 360:.2g} h per 10 orbits on one core here by "
             "the cost model of ringbox.paper.experiments).",
             "Averages and the spectrum from the relaxation time (MSER), never before "
             f"{STRUCTURED_SETTLING_ORBITS:g} orbits; the KS test is of the "
             "last snapshot (ringbox.paper.summary.summarize). A spectral peak is a regular "
             "oscillation when it stands above the fitted red-noise background and carries at "
             "least half of the variance (analysis.peak_period); wakes need a crest of "
             "contrast MIN_WAKE_CONTRAST in at least half of the snapshots (README, Analysis)."]
    return Experiment("fig4", f"Fig. 4: unstructured (tau 0.3) and structured (tau 1.2) rings, "
                      f"N = {n} (epsilon 0.4, r_h/2r_p 0.675)", tuple(runs),
                      ("vx_rms", "local_vx_rms", "spectrum_peak_period"), "tau",
                      t_min_floor_orbits=STRUCTURED_SETTLING_ORBITS, checks=_fig4_checks,
                      notes=tuple(notes),
                      command="" if n == FIG4_N else f"--n {n}")


def _fig4_checks(exp: Experiment, summaries: dict) -> list[Check]:
    s03, s12 = (summaries.get(r.name) or {} for r in exp.runs)
    p12 = s12.get("spectrum_peak_period")
    lo, hi = PEAK_BAND

    def cmp(value, bound, above):
        return None if value is None else (value > bound if above else value < bound)

    def bulk_dominates(s):
        b, l_ = s.get("bulk_vx_rms"), s.get("local_vx_rms")
        return None if b is None or l_ is None else b > l_

    def fmt(s):
        return f"bulk {_g(s.get('bulk_vx_rms'))}, local {_g(s.get('local_vx_rms'))}"

    b03 = bulk_dominates(s03)
    return [
        Check(f"tau 1.2: spectral peak near {PEAK_PERIOD:g} t_K ({lo:g}-{hi:g}; Fig. 6)",
              None if not s12 else p12 is not None and lo < p12 < hi, _g(p12)),
        Check("tau 0.3: no significant spectral peak (Fig. 6)",
              None if not s03 else s03.get("spectrum_peak_period") is None,
              _g(s03.get("spectrum_peak_period"))),
        Check("tau 1.2: KS probability of a Gaussian vx below 1e-6 (Figs. 8c, 9)",
              cmp(s12.get("ks_probability"), 1e-6, False), _g(s12.get("ks_probability"))),
        Check("tau 0.3: KS probability above 0.01 (Fig. 9)",
              cmp(s03.get("ks_probability"), 0.01, True), _g(s03.get("ks_probability"))),
        Check("tau 1.2: the bulk vx dispersion dominates the local one (Fig. 11)",
              bulk_dominates(s12), fmt(s12)),
        Check("tau 0.3: the bulk vx dispersion does not dominate (Fig. 11)",
              None if b03 is None else not b03, fmt(s03)),
        Check("tau 0.3: no wakes, so no lambda_ob (Table 4: -; Fig. 13a)",
              None if not s03 else s03.get("lambda_ob") is None,
              f"{_g(s03.get('lambda_ob'))} (a crest in {s03.get('n_wake_snapshots')} of "
              f"{s03.get('n_snapshots_used')} snapshots)"),
    ]


# --- Fig. 7: the oscillation period against N, tau, epsilon and r_h/2r_p ------------------------

# the paper does not give its runs' lengths; 15 orbits leave 10 after the structured runs'
# settling time for the spectrum (its resolution in period ~ period^2 / 10 t_K)
FIG7_ORBITS = 15.0
FIG7_BOX = 59.3  # r_h: L = 80 m at r_h/2r_p 0.675 (panels b, c)
FIG7_EPSILONS = (0.1, 0.25, 0.4)  # panel c: the paper does not list its values; these span them


def fig7() -> Experiment:
    cad = dict(orbits=FIG7_ORBITS, snapshot_every=1.0, checkpoint_every=0.25, seed=1)
    peak = Reference(PEAK_PERIOD, None, source="Figs. 6, 7 (~0.6 t_K)")
    runs = []
    for row in table("table3_vs_N")[:2]:  # panel a: Table 3's first two boxes
        n = int(row["N"])
        runs.append(RunSpec(f"a_n{n}", dict(cad, n=n, lx=float(row["Lx"]), ly=float(row["Ly"]),
                                             epsilon=0.4, rh_ratio=0.675),
                            {"panel": "a", "n": n}, {"spectrum_peak_period": peak}))
    for tau, n in ((0.8, 1630), (1.0, 2038), (1.2, 2444)):  # panel b
        runs.append(RunSpec(f"b_tau{tau:.1f}", dict(cad, n=n, lx=FIG7_BOX, ly=FIG7_BOX,
                                                    epsilon=0.4, rh_ratio=0.675),
                            {"panel": "b", "tau": tau, "n": n}, {"spectrum_peak_period": peak}))
    for eps in FIG7_EPSILONS:  # panel c: tau 1.1, N 2240
        runs.append(RunSpec(f"c_eps{eps:g}", dict(cad, n=2240, lx=FIG7_BOX, ly=FIG7_BOX,
                                                  epsilon=eps, rh_ratio=0.675),
                            {"panel": "c", "epsilon": eps, "n": 2240},
                            {"spectrum_peak_period": peak}))
    rh_runs = ((0.675, dict(tau=0.6, lx=FIG7_BOX, ly=FIG7_BOX)),  # the panel-b box at tau 0.6
               (0.82, dict(n=2400, lx=68.2, ly=68.2)), (1.0, dict(n=3744, lx=70.0, ly=70.0)))
    for rh, size in rh_runs:  # panel d: tau 0.6, epsilon 0.5
        runs.append(RunSpec(f"d_rh{rh:g}", dict(cad, **size, epsilon=0.5, rh_ratio=rh),
                            {"panel": "d", "rh_ratio": rh}, {}))
    exp = Experiment("fig7", "Fig. 7: period of the vx_rms oscillation against N, tau, epsilon "
                     "and r_h/2r_p", tuple(runs), ("spectrum_peak_period",), "panel",
                     t_min_floor_orbits=STRUCTURED_SETTLING_ORBITS, checks=_fig7_checks)
    notes = ("Panel c's epsilons are not listed in the paper; 0.1, 0.25, 0.4 are taken. Panel d "
             "at r_h/2r_p 0.675 uses panel b's box at tau 0.6. Only the structured panels a-c "
             "have a paper value (~0.6 t_K, Fig. 6); panel d is checked for its trend.",
             *_cost_notes(exp))
    return replace(exp, notes=notes)


def _fig7_checks(exp: Experiment, summaries: dict) -> list[Check]:
    periods = {r.name: (summaries.get(r.name) or {}).get("spectrum_peak_period")
               for r in exp.runs}
    ac = [p for name, p in periods.items() if name[0] in "abc"]
    found = [p for p in ac if p is not None]
    d = [periods[r.name] for r in exp.runs if r.params["panel"] == "d"]
    return [
        Check(f"panels a-c: the period depends little on N, tau and epsilon (largest / smallest "
              f"< {FIG7_SPREAD:g}, every run with a peak)",
              None if not found else len(found) == len(ac) and max(found) / min(found) <
              FIG7_SPREAD, ", ".join(f"{k}: {_g(v)}" for k, v in periods.items() if k[0] in "abc")),
        Check("panel d: the period grows with r_h/2r_p",
              None if any(p is None for p in d) or not d else all(
                  b > a for a, b in zip(d, d[1:], strict=False)),
              ", ".join(f"{r.name}: {_g(periods[r.name])}" for r in exp.runs
                        if r.params["panel"] == "d")),
    ]


# --- registry -----------------------------------------------------------------------------------

EXPERIMENTS: dict[str, Callable[..., Experiment]] = {
    "table1": table1, "table2": table2, "table3": table3, "table4": table4, "fig4": fig4,
    "fig7": fig7,
}
OPTIONS = {"table1": ("step_study",), "fig4": ("n",)}  # the keyword options each one takes


METHODS = {"gravity": ("direct", "tree"), "integrator": ("hermite", "sei")}
# --fastest: the fastest validated method at each run's N. SEI at its default step and collision
# checks (docs/validation/collision_checks.md); gravity by N: the float32 direct sum
# (docs/validation/accuracy.md) below TREE_FASTER_N, the tree above it. Measured (SEI, a whole
# step, 2 threads; docs/guide/performance.md): at N 21290 the float32 sum takes 75 ms against the
# tree's 94, at 42780 297 ms against 184.
TREE_FASTER_N = 30000
FASTEST = "fastest"


def fastest_method(n: int) -> dict:
    """The RingConfig method keys of the fastest validated method for N particles."""
    if n < TREE_FASTER_N:
        return dict(integrator="sei", gravity="direct", gravity_precision="float32")
    return dict(integrator="sei", gravity="tree", gravity_precision="float64")


def with_method(exp: Experiment, gravity: str | None = None,
                integrator: str | None = None, *, fastest: bool = False) -> Experiment:
    """Every run of ``exp`` with another gravity solver and/or integrator (None: as defined),
    or with ``fastest`` each run by ``fastest_method`` of its N. The run names stay; the
    method is part of each pinned config (a file made with another method is refused), of
    the note, of the command and of the default directory."""
    chosen = {k: v for k, v in (("gravity", gravity), ("integrator", integrator)) if v}
    for key, value in chosen.items():
        if value not in METHODS[key]:
            raise ConfigError(f"--{key} must be one of {', '.join(METHODS[key])}, got {value!r}.")
    if fastest and chosen:
        raise ConfigError(f"--fastest chooses the method of every run; not with "
                          f"{', '.join('--' + k for k in chosen)}.")
    if not chosen and not fastest:
        return exp
    direct_costs = set(_cost_notes(exp))  # the O(N^2) Hermite cost model no longer applies
    notes = tuple(n for n in exp.notes if n not in direct_costs)
    if fastest:
        runs = tuple(replace(r, inputs=dict(r.inputs, **fastest_method(r.config.n)))
                     for r in exp.runs)
        flags, method = "--fastest", FASTEST
        said = (f"the fastest validated method at each N (`--fastest`): SEI at its default step "
                f"with collision checks, float32 direct gravity below N {TREE_FASTER_N}, the "
                "tree above it")
    else:
        runs = tuple(replace(r, inputs=dict(r.inputs, **chosen)) for r in exp.runs)
        flags = " ".join(f"--{k} {v}" for k, v in chosen.items())
        method = ""
        said = (f"every run with {', '.join(f'{k} = {v}' for k, v in chosen.items())} "
                f"(`{flags}`) instead of the defaults of RingConfig")
    return replace(exp, runs=runs, command=" ".join(x for x in (exp.command, flags) if x),
                   method=method, notes=notes + (f"Method: {said}; the run table gives each "
                                                 "run's measured cost.",))


def get(name: str, *, quick: bool = False, gravity: str | None = None,
        integrator: str | None = None, fastest: bool = False, **options) -> Experiment:
    """The experiment ``name`` (see ``EXPERIMENTS``); options None are left at their default.
    ``gravity``, ``integrator`` and ``fastest`` apply to every experiment (``with_method``)."""
    return with_method(_get(name, quick=quick, **options), gravity, integrator,
                       fastest=fastest)


def _get(name: str, *, quick: bool = False, **options) -> Experiment:
    if name not in EXPERIMENTS:
        raise ConfigError(f"Unknown experiment {name!r}; the experiments are "
                          f"{', '.join(EXPERIMENTS)}.")
    # "not given" is None (or a flag's False): 0 is a value, and an error where it is too small
    options = {k: v for k, v in options.items() if v is not None and v is not False}
    bad = [k for k in options if k not in OPTIONS.get(name, ())]
    if bad:
        flag = "--" + bad[0].replace("_", "-")
        raise ConfigError(f"{flag} does not apply to {name}; it applies to "
                          f"{', '.join(e for e, o in OPTIONS.items() if bad[0] in o)}.")
    if not quick:
        return EXPERIMENTS[name](**options)
    typed = EXPERIMENTS[name](**options).command  # the options as the user gives them
    scaled = ""
    large = name in ("table3", "table4")
    area = QUICK_AREA_LARGE if large else QUICK_AREA
    if name == "fig4":  # its run names carry N: the smaller N is the experiment's parameter
        options["n"] = max(QUICK_MIN_N, round(options.get("n", FIG4_N) * area))
        scaled, area = f"N = {options['n']} (N x {QUICK_AREA:g})", 1.0
    exp = _quickened(EXPERIMENTS[name](**options),
                     QUICK_ORBITS_LARGE if large else QUICK_ORBITS, area, scaled)
    return replace(exp, command=" ".join(x for x in ("--quick", typed) if x))
