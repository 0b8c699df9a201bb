"""Speed benchmarks: ``ringbox bench`` (the one implementation; benchmarks/ scripts wrap it).

Two tables, measured in one process so their ratios are meaningful:

1. The kernel table (``kernel_table``): the direct gravity kernel alone (acc + jerk over nearest
   images) as pair interactions per second (N (N - 1) per call), and the full Hermite step as
   particle-steps per second; medians of interleaved repeats.
2. The scaling table (``scaling_table``): for each N at the paper's parameters for that N
   (``case_config``), ringbox {hermite, sei} x {direct, tree, gpu} with collisions (SEI also
   direct32 and gpu32; gpu and gpu32 where a CUDA GPU is found, ``measurable``), and REBOUND (SEI,
   tree gravity, tree collisions, constant epsilon: benchmarks/rebound_sheet.py, launched as a
   SEPARATE process when it and rebound are found; ringbox never imports rebound) on the same
   initial state. Each code runs ``warmup`` untimed steps (compilation, tree allocation, the
   first collisions), then ``steps`` timed ones; seconds per orbit = seconds per step x steps
   per orbit (SEI: 1 / dt; Hermite: measured from its own step criterion over the timed steps),
   so a large N costs a fixed number of steps, not an orbit. The states are the paper's initial
   conditions, not relaxed rings: collisions are rarer than in a clumpy ring and Hermite's
   steps are those of the start-up.

Wall and process-CPU seconds are both recorded: the machine is shared, and cpu/wall says how
much of the wall time the process actually got (ringbox runs numba's threads, REBOUND's wheel
one thread). Each ringbox row also carries a per-part profile of its timed steps (gravity, the
integrator's own work, boundaries + collisions, the gravity update after collisions).
"""

from __future__ import annotations

import importlib.util
import json
import math
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from ..core import units
from ..core.config import RingConfig
from ..core.initial import initial_conditions
from ..core.kernels.gravity import gravity_direct
from ..core.simulation import Simulation

# The paper's parameters for that N: (label, RingConfig inputs).
_TAU12 = dict(epsilon=0.4, rh_ratio=0.675)  # Fig. 4 and Table 3: tau 1.2
CASES = {
    1600: ("Table 1, tau 0.4", dict(n=1600, lx=68.3, ly=68.3, epsilon=0.5, rh_ratio=0.82)),
    5052: ("Fig. 4, tau 1.2", dict(n=5052, lx=85.2, ly=85.2, **_TAU12)),
    21290: ("Table 3, 120 x 260", dict(n=21290, lx=120.0, ly=260.0, **_TAU12)),
    42780: ("Table 3, 240 x 260", dict(n=42780, lx=240.0, ly=260.0, **_TAU12)),
}
SCALED_TAU = 1.2  # any other N: tau 1.2 (Fig. 4's physics) in a square box scaled to hold N
QUICK_NS = (1600, 5052)
FULL_NS = (1600, 5052, 21290, 42780, 100_000)
LARGE_N = 1_000_000  # --full: one full SEI step at this N (no REBOUND, no rounds)
LARGE_COMBOS = (("sei", "tree"), ("sei", "tree32"), ("sei", "tree32+far8"))
# One direct evaluation above this many pair terms takes more than ~60 s here (1.2e9 pairs/s
# on 2 threads, README; 68 s at N 1e5 on one thread, docs/performance/tree_accuracy.md):
# the direct rows are skipped above it.
DIRECT_MAX_PAIRS = 5e9
# Timed steps per N in the full table (after WARMUP_STEPS): enough for a stable median at
# small N, a fixed few at large N where one step takes seconds.
FULL_STEPS = {1600: 20, 5052: 10, 21290: 3, 42780: 2, 100_000: 2}
FULL_REPEATS = 3  # --full: interleaved rounds per N (single timings moved 2x between runs)
WARMUP_STEPS = 2
FIT_MIN_N = 10_000  # the cost-per-orbit exponent is fitted above this N
HARNESS = Path(__file__).resolve().parents[3] / "benchmarks" / "rebound_sheet.py"
# (integrator, gravity method); "direct32" is direct gravity in float32 pair arithmetic
# (RingConfig.gravity_precision, validation/accuracy.py), which exists for SEI only, and
# "gpu32" its GPU sum (docs/guide/gpu.md); "tree32" the tree with float32 interaction lists
# (SEI only, docs/validation/tree32.md). A method whose solver cannot be built in this
# process (GravitySolver.available(): gpu, gpu32 without a CUDA GPU) is left out with a note.
# "+far8": SEI's far self-gravity kicked every 8 steps (RingConfig.far_every,
# docs/validation/far_every.md).
COMBOS = (("hermite", "direct"), ("hermite", "tree"), ("hermite", "gpu"), ("sei", "direct"),
          ("sei", "direct32"), ("sei", "direct32+far8"), ("sei", "tree"), ("sei", "tree32"),
          ("sei", "tree32+far8"), ("sei", "gpu"), ("sei", "gpu32"))
FLOAT32_SUFFIX = "32"
FAR_MARK = "+far"


def method_inputs(integrator: str, gravity: str) -> dict:
    """RingConfig inputs of a COMBOS entry."""
    gravity, _, far = gravity.partition(FAR_MARK)
    inputs = dict(integrator=integrator, gravity=gravity, gravity_precision="float64",
                  far_every=int(far) if far else 1)
    if gravity.endswith(FLOAT32_SUFFIX):
        inputs.update(gravity=gravity[:-len(FLOAT32_SUFFIX)], gravity_precision="float32")
    return inputs


def method_label(cfg: RingConfig) -> str:
    """The gravity column of a row: the COMBOS name of cfg's method."""
    return (cfg.gravity + (FLOAT32_SUFFIX if cfg.gravity_precision == "float32" else "")
            + (f"{FAR_MARK}{cfg.far_every}" if cfg.far_every > 1 else ""))


def measurable(combos) -> tuple[tuple, list[str]]:
    """(the combos this process can time, notes on the others and on the GPU used). Left out:
    a method whose solver cannot be built here (no CUDA GPU for gpu, gpu32), and the GPU ones
    under numba's CUDA simulator, which runs the kernels as Python: its times say nothing of
    a GPU, and at the table's N it would take hours."""
    from ..core.gravity import GRAVITY_SOLVERS
    from ..core.gravity.gpu import GpuGravity

    gpu = [c for c in combos if issubclass(GRAVITY_SOLVERS.get(c[1], object), GpuGravity)]
    if not gpu:
        return tuple(combos), []
    names = ", ".join(dict.fromkeys(c[1] for c in gpu))
    if not all(GRAVITY_SOLVERS[c[1]].available() for c in gpu):
        why = "no CUDA GPU (numba.cuda finds none)"
    elif numba.config.ENABLE_CUDASIM:
        why = "numba's CUDA simulator is on (NUMBA_ENABLE_CUDASIM), which times Python"
    else:
        return tuple(combos), [f"{names}: on the GPU {gpu_name()} (numba.cuda); the state "
                               "stays on the host: positions go to the GPU and the fields "
                               "come back at every evaluation"]
    return tuple(c for c in combos if c not in gpu), [f"{names}: not measured, {why}"]


def gpu_name() -> str:
    """The name of numba.cuda's current device (the GPU the gpu rows ran on)."""
    from numba import cuda

    name = cuda.get_current_device().name
    return name.decode() if isinstance(name, bytes) else str(name)


def median_time(fn, repeats: int = 7) -> float:
    """Median wall time of ``repeats`` calls of fn."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def case_config(n: int, **changes) -> tuple[str, RingConfig]:
    """(label, config) at the paper's parameters for n; other n: tau 1.2 in a square box."""
    if n in CASES:
        label, params = CASES[n]
    else:
        label, params = f"tau {SCALED_TAU}, box scaled", dict(n=n, tau=SCALED_TAU, **_TAU12)
    return label, RingConfig(**params).replace(**changes)


# --- the kernel table (pairs/s, quoted in the README) --------------------------------------


def bench_case(n: int, repeats: int = 7, steps: int = 20) -> dict:
    label, cfg = case_config(n)
    sim = Simulation(cfg)
    for _ in range(5):  # compile, and let the first collisions happen
        sim.step(sim.timestep())
    g = np.empty_like(sim.pos)
    jg = np.empty_like(sim.pos)
    box = sim.box

    def kernel():
        gravity_direct(sim.pos, sim.vel, box.lx, box.ly, box.offset(sim.t), units.MASS, g, jg)

    def full_steps():
        for _ in range(steps):
            sim.step(sim.timestep())

    # interleaved, so a burst of load elsewhere hits both figures alike
    kernel_times, step_times = [], []
    for _ in range(repeats):
        kernel_times.append(median_time(kernel, 1))
        step_times.append(median_time(full_steps, 1) / steps)
    t_kernel = float(np.median(kernel_times))
    t_step = float(np.median(step_times))
    return {"n": n, "case": label, "kernel_s": t_kernel, "pairs_per_s": n * (n - 1) / t_kernel,
            "step_s": t_step, "particle_steps_per_s": n / t_step,
            "step_over_kernel": t_step / t_kernel}


def kernel_table(ns=QUICK_NS, repeats: int = 9, steps: int = 10) -> tuple[list[dict], str]:
    rows = [bench_case(n, repeats, steps) for n in ns]
    lines = [f"Kernel: direct gravity (acc + jerk) vs full Hermite step, medians of {repeats}",
             f"{'N':>7}  {'case':<20} {'kernel ms':>10} {'pairs/s':>10} {'step ms':>9} "
             f"{'particle-steps/s':>17} {'step/kernel':>11}"]
    for r in rows:
        lines.append(f"{r['n']:>7}  {r['case']:<20} {1e3 * r['kernel_s']:>10.2f} "
                     f"{r['pairs_per_s']:>10.3g} {1e3 * r['step_s']:>9.2f} "
                     f"{r['particle_steps_per_s']:>17.3g} {r['step_over_kernel']:>11.2f}")
    return rows, "\n".join(lines)


# --- ringbox timings with a per-part profile ------------------------------------------------


# The profile's parts (the JSON's profile_s_per_step keys) from the simulation's own timer
# categories (timers.py); the integrator's own work (drift / predict-correct, the step
# criterion) is what is left of the step.
PROFILE_PARTS = {"gravity": ("gravity",), "near": ("gravity_near",),
                 "collisions": ("boundaries", "collisions"), "update": ("gravity_update",)}


def profile(seconds: dict, steps: int, wall: float) -> dict:
    """Seconds per step of each part, from a Simulation's ``timers.seconds`` over ``steps``
    steps of ``wall`` seconds."""
    parts = {part: sum(seconds.get(c, 0.0) for c in cats) / steps
             for part, cats in PROFILE_PARTS.items()}
    parts["integrator"] = wall / steps - sum(parts.values())
    return parts


def _advance(sim: Simulation) -> float:
    """One step as ``Simulation.run`` takes it (criterion, then step); returns h."""
    prep = sim.prepare()
    h = sim.timestep(prep)
    sim.step(h, prep)
    return h


WARM_N = 200  # a tiny run that loads every kernel from numba's cache before any timing


def warm_up_kernels(combos=COMBOS) -> None:
    """Load (or compile) every kernel a timed step may call, gravity_delta included, so that
    no timed step carries a first call's loading from numba's cache."""
    for integrator, gravity in combos:
        _, cfg = case_config(WARM_N, **method_inputs(integrator, gravity))
        sim = Simulation(cfg)
        _advance(sim)
        changed = np.array([0], dtype=np.int64)
        sim.gravity.update(sim.pos, sim.vel, sim.pos[:1] + 0.01, sim.vel[:1], changed, sim.t,
                           sim.g.copy(), sim.jg.copy())


def time_ringbox(cfg: RingConfig, steps: int, warmup: int, pos=None, vel=None) -> dict:
    """Wall and CPU seconds of ``steps`` steps after ``warmup`` untimed ones, with a profile;
    with far_every = k both rounded up to whole cycles of k steps (each has one far kick)."""
    k = cfg.far_every
    steps, warmup = -(-steps // k) * k, -(-warmup // k) * k
    sim = Simulation(cfg, pos=None if pos is None else pos.copy(),
                     vel=None if vel is None else vel.copy())
    for _ in range(warmup):
        _advance(sim)
    sim.timers.reset()
    h_sum = 0.0
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        h_sum += _advance(sim)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    steps_per_orbit = units.T_ORBIT * steps / h_sum
    parts = profile(sim.timers.seconds, steps, wall)
    return {"code": "ringbox", "integrator": cfg.integrator, "gravity": method_label(cfg),
            "n": cfg.n, "steps": steps, "wall_s": wall, "cpu_s": cpu,
            "threads": numba.get_num_threads(), "steps_per_orbit": steps_per_orbit,
            "s_per_step": wall / steps, "s_per_orbit": wall / steps * steps_per_orbit,
            "cpu_s_per_orbit": cpu / steps * steps_per_orbit,
            "particle_steps_per_s": cfg.n * steps / wall, "profile_s_per_step": parts}


def time_large(n: int, combos=LARGE_COMBOS, log=None) -> list[dict]:
    """One full SEI step (gravity, drift, collisions) at n for each of ``combos``, timed after
    the Simulation's start-up evaluation (no untimed step: at 1e6 one takes seconds). Call
    after smaller runs have loaded the kernels."""
    label, cfg = case_config(n)
    pos, vel, _, _ = initial_conditions(cfg)
    rows = []
    for c in combos:
        rows.append(time_ringbox(cfg.replace(**method_inputs(*c)), 1, 0, pos, vel)
                    | {"case": label, "lx": cfg.lx, "ly": cfg.ly})
        if log:
            log(rows[-1])
    return rows


# --- the cost of the viscosity's accumulation ------------------------------------------------

# (integrator, gravity) rows of the transport table: the paper's Hermite and the fast SEI kinds
TRANSPORT_COMBOS = (("hermite", "direct"), ("sei", "direct32"), ("sei", "tree"))
TRANSPORT_ORBITS = {1600: 0.5, 5052: 0.2}  # per timed run: about 30 samples, 5-40 s each
TRANSPORT_REPEATS = 3
TRANSPORT_WARM_ORBITS = 0.02  # an untimed start: set-up, kernels, the first commits


def time_run(cfg: RingConfig, path: Path) -> tuple[float, dict]:
    """(wall seconds per orbit, each timer category's seconds per orbit) of ``Simulation.run`` over
    cfg.orbits, continued from an untimed start of TRANSPORT_WARM_ORBITS (the initial
    conditions, the file's creation and its first commits cancel out): the stepping, samples
    and the end's snapshot and checkpoint commit, as a run pays them."""
    sim = Simulation(cfg)
    sim.run(orbits=TRANSPORT_WARM_ORBITS, output=path, force=True)
    sim.timers.reset()
    t0 = time.perf_counter()
    sim.run(orbits=TRANSPORT_WARM_ORBITS + cfg.orbits)
    wall = time.perf_counter() - t0
    return wall / cfg.orbits, {k: v / cfg.orbits for k, v in sim.timers.seconds.items()}


def transport_table(ns=(1600, 5052), combos=None, repeats=TRANSPORT_REPEATS,
                    orbits=None, log=None) -> list[dict]:
    """Runs with ``record_viscosity`` on and off, interleaved ``repeats`` times on the same
    initial state (the paper's for that N, ``case_config``), at the default sample cadence:
    the median seconds per orbit of each, their ratio, and the share of the "on" runs spent in
    the transport timer (the solver's stress and the columns, per sample). The collision
    kernel's tallies, each step, are inside the collisions timer. combos: (integrator,
    gravity) pairs, TRANSPORT_COMBOS by default."""
    combos = TRANSPORT_COMBOS if combos is None else combos
    warm_up_kernels(combos)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in ns:
            for integrator, gravity in combos:
                _, cfg = case_config(n, **method_inputs(integrator, gravity),
                                     orbits=(orbits or TRANSPORT_ORBITS.get(n, 0.05)))
                times = {True: [], False: []}
                parts = {True: [], False: []}
                for rep in range(repeats + 1):  # the first round loads the kernels: untimed
                    for flag in (True, False):
                        s, cats = time_run(cfg.replace(record_viscosity=flag),
                                           Path(tmp) / f"{flag}.h5")
                        if rep:
                            times[flag].append(s)
                            parts[flag].append(cats)
                row = {"n": n, "integrator": integrator, "gravity": gravity,
                       "orbits": cfg.orbits, "repeats": repeats,
                       "s_per_orbit_on": float(np.median(times[True])),
                       "s_per_orbit_off": float(np.median(times[False])),
                       "transport_share": float(np.median(
                           [c["transport"] / s for c, s in zip(parts[True], times[True],
                                                               strict=True)])),
                       # each timer category's median seconds per orbit, on and off
                       "profile_on": _median_parts(parts[True]),
                       "profile_off": _median_parts(parts[False])}
                row["ratio"] = row["s_per_orbit_on"] / row["s_per_orbit_off"]
                rows.append(row)
                if log is not None:
                    log(row)
    return rows


def _median_parts(runs: list[dict]) -> dict:
    return {k: float(np.median([r.get(k, 0.0) for r in runs])) for k in runs[0]}


def format_transport(rows) -> str:
    lines = ["Viscosity accumulation (record_viscosity on / off; whole runs, medians):",
             f"{'N':>6} {'method':<16} {'on s/orbit':>11} {'off s/orbit':>11} {'ratio':>6} "
             f"{'transport':>9}"]
    for r in rows:
        lines.append(f"{r['n']:>6} {r['integrator'] + ' ' + r['gravity']:<16} "
                     f"{r['s_per_orbit_on']:>11.3g} {r['s_per_orbit_off']:>11.3g} "
                     f"{r['ratio']:>6.3f} {100 * r['transport_share']:>8.1f}%")
    return "\n".join(lines)


# --- REBOUND, as a separate process -----------------------------------------------------------


def rebound_available(harness: Path | None = None) -> str | None:
    """None if the REBOUND column can be run, else why not (a note for the table)."""
    harness = HARNESS if harness is None else harness
    if not harness.is_file():
        return (f"REBOUND column skipped: the harness {harness} is not here (a source "
                "checkout has it)")
    if importlib.util.find_spec("rebound") is None:  # looks, does not import
        return "REBOUND column skipped: rebound is not installed (pip install ringbox[bench])"
    return None


def time_rebound(npz: Path, cfg: RingConfig, steps: int, warmup: int,
                 harness: Path | None = None, python=sys.executable) -> dict:
    """The REBOUND harness on the same start (SEI at ringbox's dt_sei), in its own process."""
    harness = HARNESS if harness is None else harness
    dt_orbits = cfg.dt_sei / units.T_ORBIT
    cmd = [python, str(harness), "--initial", str(npz), "--lx", repr(cfg.lx), "--ly",
           repr(cfg.ly), "--epsilon", repr(cfg.epsilon), "--rh-ratio", repr(cfg.rh_ratio),
           "--dt", repr(dt_orbits), "--steps", str(steps), "--warmup-steps", str(warmup),
           "--sample-every", repr(steps * dt_orbits), "--no-overlap"]
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    base = {"code": "rebound", "integrator": "sei", "gravity": "tree", "n": cfg.n}
    if r.returncode != 0:
        return base | {"error": (r.stderr.strip().splitlines() or ["failed"])[-1]}
    out = json.loads(r.stdout.strip().splitlines()[-1])
    steps_per_orbit = 1.0 / dt_orbits
    return base | {"version": out["version"], "steps": out["steps"], "wall_s": out["wall_s"],
                   "cpu_s": out["cpu_s"], "threads": 1, "steps_per_orbit": steps_per_orbit,
                   "s_per_step": out["wall_s"] / out["steps"],
                   "s_per_orbit": out["wall_s"] / out["steps"] * steps_per_orbit,
                   "cpu_s_per_orbit": out["cpu_s"] / out["steps"] * steps_per_orbit,
                   "particle_steps_per_s": out["particle_steps_per_s"],
                   "collisions": out["collisions"]}


# --- the scaling table --------------------------------------------------------------------------


def _median_run(runs: list[dict]) -> dict:
    """The run with the median s/orbit (an actual run, so its profile and CPU seconds belong
    to it), with every run's s/orbit kept beside it."""
    ok = [r for r in runs if "error" not in r]
    if not ok:
        return runs[-1]
    ok.sort(key=lambda r: r["s_per_orbit"])
    return ok[(len(ok) - 1) // 2] | {"s_per_orbit_runs": [r["s_per_orbit"] for r in runs
                                                         if "error" not in r]}


def scaling_table(ns, steps=None, warmup: int = WARMUP_STEPS, with_rebound: bool = True,
                  large: int | None = None, combos=None, log=None,
                  repeats: int = 1) -> dict:
    """Time every code for each n; returns {"rows": [...], "notes": [...]}. ``steps``: timed
    steps per n (default FULL_STEPS, else 3); ``repeats``: rounds over all the codes of one n,
    interleaved so that a burst of load elsewhere hits every code alike; each row is the
    median round of its code; ``log``: called with each result as it comes."""
    combos, notes = measurable(COMBOS if combos is None else combos)
    if with_rebound:
        why = rebound_available()
        if why:
            notes.append(why)
            with_rebound = False
    warm_up_kernels(combos)
    rows = []
    with tempfile.TemporaryDirectory(prefix="ringbox_bench_") as tmp:
        for n in ns:
            k = steps if steps is not None else FULL_STEPS.get(n, 3)
            label, cfg = case_config(n)
            pos, vel, _, _ = initial_conditions(cfg)
            direct = [c for c in combos if c[1].startswith("direct")]
            if n * (n - 1) > DIRECT_MAX_PAIRS and direct:
                notes.append(f"N {n}: direct gravity skipped (one evaluation would take "
                             f"over a minute here: {n * (n - 1):.2g} pair terms)")
            todo = [c for c in combos if c not in direct or n * (n - 1) <= DIRECT_MAX_PAIRS]
            npz = Path(tmp) / f"start_{n}.npz"
            if with_rebound:
                np.savez(npz, pos=pos, vel=vel)
                todo.append(("rebound", None))
            runs = {c: [] for c in todo}
            for _ in range(repeats):
                for c in todo:
                    if c[0] == "rebound":
                        r = time_rebound(npz, cfg.replace(integrator="sei"), k, warmup)
                    else:
                        r = time_ringbox(cfg.replace(**method_inputs(*c)), k, warmup, pos,
                                         vel)
                    runs[c].append(r | {"case": label, "lx": cfg.lx, "ly": cfg.ly})
                    if log:
                        log(runs[c][-1])
            rows.extend(_median_run(runs[c]) for c in todo)
    if large:
        rows.extend(time_large(large, log=log))
        notes.append(f"N {large}: one full SEI step each (gravity, drift, collisions), after "
                     "the start-up evaluation; no REBOUND row")
    if repeats > 1:
        notes.append(f"each row: the median of {repeats} interleaved rounds (s_per_orbit_runs "
                     f"in the JSON){f'; N {large}: one step' if large else ''}")
    return {"rows": rows, "notes": notes}


def _ratios(rows, r):
    """REBOUND / ringbox s/orbit (wall, CPU) for ringbox row r, from the REBOUND row of its N."""
    peer = next((p for p in rows if p["code"] == "rebound" and p["n"] == r["n"]
                 and "error" not in p), None)
    if peer is None or r["code"] != "ringbox":
        return None, None
    return (peer["s_per_orbit"] / r["s_per_orbit"],
            peer["cpu_s_per_orbit"] / r["cpu_s_per_orbit"])


def _fit_rows(rows, integrator, gravity, min_n):
    """The ringbox rows of one method with n >= min_n: what the exponents are fitted over."""
    return [r for r in rows if r["code"] == "ringbox" and r["gravity"] == gravity
            and r["n"] >= min_n and r["integrator"] == integrator]


def fit_exponent(rows, integrator="sei", gravity="tree", min_n=FIT_MIN_N, key="s_per_orbit"):
    """Least-squares slope of log ``key`` (s_per_orbit: wall; cpu_s_per_orbit: CPU) against
    log N over ringbox rows of that method with n >= min_n; None below two points."""
    pts = sorted((r["n"], r[key]) for r in _fit_rows(rows, integrator, gravity, min_n))
    if len(pts) < 2:
        return None
    n, s = np.log(np.array(pts, float)).T
    return float(np.polyfit(n, s, 1)[0])


def nlogn_exponent(rows, gravity="tree") -> float:
    """The slope of log(N log N) against log N over the same N as fit_exponent: what "no faster
    than N log N" allows."""
    ns = sorted({r["n"] for r in _fit_rows(rows, "sei", gravity, FIT_MIN_N)})
    x = np.log(np.array(ns, float))
    return float(np.polyfit(x, x + np.log(x), 1)[0])


def format_scaling(result) -> str:
    rows = result["rows"]
    lines = [f"{'N':>7} {'case':<20} {'code':<8} {'integrator':<15} {'gravity':<13} "
             f"{'steps/orbit':>11} {'s/step':>9} {'s/orbit':>9} {'part-steps/s':>12} "
             f"{'cpu/wall':>8} {'RB/rb wall':>10} {'RB/rb cpu':>9}"]
    for r in rows:
        head = (f"{r['n']:>7} {r['case']:<20} {r['code']:<8} {r['integrator']:<15} "
                f"{r['gravity']:<13} ")
        if "error" in r:
            lines.append(head + f"error: {r['error']}")
            continue
        wall, cpu = _ratios(rows, r)
        fmt = lambda x: f"{x:.2f}x" if x is not None else "-"  # noqa: E731
        lines.append(head + f"{r['steps_per_orbit']:>11.0f} {r['s_per_step']:>9.3g} "
                     f"{r['s_per_orbit']:>9.3g} {r['particle_steps_per_s']:>12.3g} "
                     f"{r['cpu_s'] / r['wall_s']:>8.2f} {fmt(wall):>10} {fmt(cpu):>9}")
    lines.append("RB/rb: REBOUND's seconds per orbit over ringbox's (> 1: ringbox is faster); "
                 "wall from wall clocks, cpu from process CPU seconds (ringbox's summed over "
                 "its threads).")
    for gravity in ("tree", "tree32"):
        p = fit_exponent(rows, gravity=gravity)
        q = fit_exponent(rows, gravity=gravity, key="cpu_s_per_orbit")
        if p is not None:
            lines.append(f"Fit s/orbit ~ N^p, ringbox sei {gravity}, N >= {FIT_MIN_N}: "
                         f"p = {p:.2f} (wall), {q:.2f} (CPU); N log N's local exponent there: "
                         f"{nlogn_exponent(rows, gravity):.2f}")
    lines.extend(f"Note: {note}" for note in result["notes"])
    return "\n".join(lines)


def format_markdown(result) -> str:
    """The scaling table as Markdown (docs and README), from a result or its saved JSON."""
    rows = result["rows"]
    lines = ["| N | case | code | integrator | gravity | steps/orbit | s/step | s/orbit | "
             "particle-steps/s | cpu/wall | REBOUND/ringbox (wall) | REBOUND/ringbox (CPU) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['n']} | {r['case']} | {r['code']} | error: {r['error']} |")
            continue
        wall, cpu = _ratios(rows, r)
        fmt = lambda x: f"{x:.2f}" if x is not None else ""  # noqa: E731
        lines.append(f"| {r['n']} | {r['case']} | {r['code']} | {r['integrator']} | "
                     f"{r['gravity']} | {r['steps_per_orbit']:.0f} | {r['s_per_step']:.3g} | "
                     f"{r['s_per_orbit']:.3g} | {r['particle_steps_per_s']:.3g} | "
                     f"{r['cpu_s'] / r['wall_s']:.2f} | {fmt(wall)} | {fmt(cpu)} |")
    return "\n".join(lines)


def format_profile(rows, ns=None) -> str:
    lines = ["Profile of one ringbox step (ms; integrator = drift or predict-correct and the "
             "step criterion)",
             f"{'N':>7} {'integrator':<8} {'gravity':<13} {'gravity ms':>10} {'near ms':>8} "
             f"{'integr. ms':>10} {'coll. ms':>9} {'update ms':>9} {'step ms':>9}"]
    for r in rows:
        p = r.get("profile_s_per_step")
        if p is None or (ns is not None and r["n"] not in ns):
            continue
        lines.append(f"{r['n']:>7} {r['integrator']:<8} {r['gravity']:<13} "
                     f"{1e3 * p['gravity']:>10.3g} {1e3 * p.get('near', 0.0):>8.3g} "
                     f"{1e3 * p['integrator']:>10.3g} "
                     f"{1e3 * p['collisions']:>9.3g} {1e3 * p['update']:>9.3g} "
                     f"{1e3 * r['s_per_step']:>9.3g}")
    return "\n".join(lines)


def plot_from_json(json_path, png_path) -> None:
    """Redraw the plot of a saved ``--json`` result."""
    plot_scaling(json.loads(Path(json_path).read_text()), png_path)


def plot_scaling(result, path) -> None:
    """Log-log s/orbit against N per code / integrator / gravity, with an N log N guide."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in result["rows"] if "error" not in r]
    fig, ax = plt.subplots(figsize=(7, 5))
    keys = sorted({(r["code"], r["integrator"], r["gravity"]) for r in rows})
    for key in keys:
        pts = sorted((r["n"], r["s_per_orbit"]) for r in rows
                     if (r["code"], r["integrator"], r["gravity"]) == key)
        n, s = np.array(pts).T
        ax.loglog(n, s, "o-" if key[0] == "ringbox" else "s--", label=" ".join(key))
    tree = sorted((r["n"], r["s_per_orbit"]) for r in rows if r["code"] == "ringbox"
                  and r["gravity"] == "tree" and r["integrator"] != "hermite"
                  and r["n"] >= FIT_MIN_N)
    if tree:
        n0, s0 = tree[0]
        n = np.geomspace(n0, max(r["n"] for r in rows), 20)
        ax.loglog(n, s0 * n * np.log(n) / (n0 * math.log(n0)), "k:", label="N log N guide")
    p = fit_exponent(result["rows"])
    q = fit_exponent(result["rows"], key="cpu_s_per_orbit")
    title = "cost per simulated orbit"
    if p is not None:
        title += f"\nringbox SEI tree above N 1e4: N^{p:.2f} (wall), N^{q:.2f} (CPU)"
    ax.set(xlabel="N", ylabel="wall s / orbit", title=title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def machine_line() -> str:
    import os

    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"{numba.get_num_threads()} numba threads, float64, load average {load}")


def main(quick: bool = False, full: bool = False, ns=None, steps=None, rebound: bool = True,
         json_path=None, plot_path=None, echo=print, repeats=None) -> dict:
    """``ringbox bench``: the kernel table and the scaling table (quick: N 1600 and 5052, a few
    steps; full: every N, and a full SEI step at 1e6); ns / steps override the sizes.

    ``json_path`` and ``plot_path`` are checked before any work (ConfigError if either cannot
    be written): the tables take minutes to tens of minutes."""
    from ..core.config import ConfigError
    from ..core.outputs import check_writable

    for path, what in ((json_path, "JSON output"), (plot_path, "plot")):
        if path:
            check_writable(path, what)
    if plot_path:
        from matplotlib.backend_bases import FigureCanvasBase

        suffix = Path(plot_path).suffix.lower().lstrip(".")
        if suffix not in FigureCanvasBase.get_supported_filetypes() or suffix == "pgf":
            raise ConfigError(f"The plot '{plot_path}' has a format matplotlib cannot write "
                              "here; end it in .png, .pdf or .svg.")
    echo(f"ringbox bench: {machine_line()}")

    def log(r):  # progress, to stderr: the full table takes tens of minutes
        print(f"  done: N {r['n']} {r['code']} {r['integrator']} {r['gravity']}: "
              f"{r.get('s_per_step', float('nan')):.3g} s/step {r.get('error', '')}",
              file=sys.stderr, flush=True)
    # the kernel table is the CPU direct sum: above DIRECT_MAX_PAIRS it would take hours, as
    # the scaling table's direct rows would
    kernel_ns = [n for n in ns or QUICK_NS if n * (n - 1) <= DIRECT_MAX_PAIRS]
    too_big = [str(n) for n in ns or QUICK_NS if n not in kernel_ns]
    k_repeats, ksteps = (3, 5) if quick else (9, 10)
    kernel_rows = []
    if kernel_ns:
        kernel_rows, text = kernel_table(kernel_ns, k_repeats, ksteps)
        echo(text)
    if too_big:
        echo(f"Kernel: N {', '.join(too_big)} skipped (the CPU direct sum, over "
             f"{DIRECT_MAX_PAIRS:.2g} pair terms)")
    if ns is None:
        ns = FULL_NS if full else QUICK_NS
    if steps is None and not full:
        steps = 3 if quick else 5
    echo(f"\nScaling: {WARMUP_STEPS} untimed steps, then "
         f"{steps if steps else 'FULL_STEPS'} timed; s/orbit = s/step x steps per orbit "
         "(SEI: 1/dt; Hermite: its own criterion over the timed steps)")
    result = scaling_table(ns, steps, with_rebound=rebound,
                           large=LARGE_N if full else None, log=log,
                           repeats=repeats if repeats is not None else
                           (FULL_REPEATS if full else 1))
    result["kernel"] = kernel_rows
    result["machine"] = machine_line()
    echo(format_scaling(result))
    echo("")
    echo(format_profile(result["rows"]))
    if json_path:
        Path(json_path).write_text(json.dumps(result, indent=2) + "\n")
    if plot_path:
        plot_scaling(result, plot_path)
    return result
