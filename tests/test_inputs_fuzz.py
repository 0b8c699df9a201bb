"""Every value a user can type (issue 11, part A): property-based fuzzing of RingConfig, its dict
and TOML paths and the ``ringbox run`` command line, and the scripted adversarial cases.

The promise: any value of any key gives a valid config (whose memory check then passes or
refuses with ConfigError) or ConfigError; on the command line, a run or exit status 2 with one
``ringbox: error: ...`` line on stderr (after at most the config's ``ringbox: warning: ...``
lines) and nothing written. The hypothesis budgets are fixed (derandomized, max_examples), so
the suite takes a bounded time in CI; docs/validation/input_bounds.md lists the bounds.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import pytest
import tomli_w
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ringbox.cli import cli
from ringbox.core.config import (
    GRAVITY_CHOICES,
    GRAVITY_PRECISION_CHOICES,
    INTEGRATOR_CHOICES,
    RESTITUTION_CHOICES,
    ConfigError,
    RingConfig,
)

GIB = 2**30
KEYS = [f.name for f in dataclasses.fields(RingConfig) if f.init]
ALL_KEYS = [f.name for f in dataclasses.fields(RingConfig)]
# The machine the fuzz pretends to run on: the memory check's outcome must not depend on CI's.
FUZZ_MEMORY = 16 * GIB

# a fixed budget: the same examples every run, a bounded time (about 10-20 s in all here)
BUDGET = dict(derandomize=True, database=None, deadline=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

# --- strategies -------------------------------------------------------------------------------

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)
EDGE_FLOATS = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 5e-324, 1e-320,
                               1e-300, 1e-200, 1e200, 1e300, 1e308, -1e308, 2.0**53, 2.0**63])
ANY_INT = st.one_of(st.integers(-10**400, 10**400), st.integers(-5, 10**7),
                    st.sampled_from([0, 1, -1, 2**53, 2**53 + 1, 2**63 - 1, 2**63, 2**64,
                                     10**12, 9223372036854775808]))
CHOICES = (*GRAVITY_CHOICES, *INTEGRATOR_CHOICES, *GRAVITY_PRECISION_CHOICES,
           *RESTITUTION_CHOICES, "n", "tau", "lx", "ly", "box")
ANY_VALUE = st.one_of(ANY_FLOAT, EDGE_FLOATS, ANY_INT, st.booleans(), st.none(),
                      st.text(max_size=6), st.sampled_from(CHOICES),
                      st.lists(st.integers(), max_size=2), st.dictionaries(st.text(max_size=2),
                                                                           st.integers(),
                                                                           max_size=1))
# values a sensible run could have, so that the fuzz also reaches valid configs often
PLAUSIBLE = {
    "tau": st.floats(0.01, 2.0), "epsilon": st.floats(0.0, 1.0), "rh_ratio": st.floats(0.3, 1.5),
    "lx": st.floats(5.0, 300.0), "ly": st.floats(5.0, 300.0), "n": st.integers(1, 5000),
    "seed": st.integers(0, 2**63 - 1), "gravity": st.sampled_from(GRAVITY_CHOICES),
    "collisions": st.booleans(), "integrator": st.sampled_from(INTEGRATOR_CHOICES),
    "alpha": st.floats(1e-3, 1.0), "dt_max": st.floats(1e-3, 3.0),
    "dt_sei": st.floats(1e-3, 3.0), "eta_coll": st.floats(1e-3, 0.99),
    "collision_sweeps": st.integers(1, 1000), "tree_theta": st.floats(0.0, 1.0),
    "gravity_precision": st.sampled_from(GRAVITY_PRECISION_CHOICES),
    "restitution": st.sampled_from(RESTITUTION_CHOICES),
    "slab_thickness": st.floats(2.5, 1e3), "max_filling": st.floats(0.01, 0.49),
    "v_init": st.floats(0.0, 100.0), "q_init_min": st.floats(0.0, 10.0),
    "orbits": st.floats(1e-3, 100.0), "sample_every": st.floats(1e-3, 10.0),
    "snapshot_every": st.floats(1e-3, 10.0), "checkpoint_every": st.floats(1e-3, 10.0),
}


@st.composite
def config_kwargs(draw, keys=KEYS):
    """Some keys, each with any value of any type or a plausible one."""
    chosen = draw(st.lists(st.sampled_from(keys), unique=True, max_size=6))
    return {k: draw(st.one_of(ANY_VALUE, PLAUSIBLE.get(k, ANY_VALUE))) for k in chosen}


# --- the checks -------------------------------------------------------------------------------


def _assert_valid(cfg: RingConfig) -> None:
    """A config that was accepted: derived quantities finite and in range, the resolution rule
    tau = n pi r_p^2 / (lx ly), event times finite, and a memory check that passes or refuses
    with ConfigError (nothing else)."""
    from ringbox.core import cadence, memory

    assert type(cfg.n) is int and 1 <= cfg.n <= 2**53
    for x in (cfg.tau, cfg.lx, cfg.ly, cfg.r_p, cfg.area, cfg.sigma, cfg.filling_factor,
              cfg.orbits * 2 * math.pi):
        assert math.isfinite(x) and x > 0, cfg
    assert cfg.tau == pytest.approx(cfg.n * math.pi * cfg.r_p**2 / (cfg.lx * cfg.ly), rel=1e-12)
    for every in (cfg.sample_every, cfg.snapshot_every, cfg.checkpoint_every):
        i = cadence.next_index(cfg.orbits * 2 * math.pi, every)
        assert math.isfinite(cadence.event_time(i, every))
    assert 0 <= cfg.seed < 2**63 and 1 <= cfg.collision_sweeps <= 1000
    try:
        memory.check_memory(cfg, available=FUZZ_MEMORY)
    except ConfigError as e:
        assert "GiB" in str(e)


def _config_or_error(make):
    """make() gives a valid config or raises ConfigError; anything else fails the test."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # RingboxWarning: valid, outside the sensible range
        try:
            cfg = make()
        except ConfigError as e:
            text = str(e)
            assert text.endswith(".") and "\n" not in text and len(text) < 2000, text
            return None
    _assert_valid(cfg)
    return cfg


# --- RingConfig, from_dict, from_toml, replace ----------------------------------------------


@settings(max_examples=1500, **BUDGET)
@given(kw=config_kwargs())
def test_any_value_of_any_key_gives_a_config_or_config_error(kw):
    cfg = _config_or_error(lambda: RingConfig(**kw))
    if cfg is not None:  # a valid config round-trips
        assert RingConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
        assert RingConfig.from_toml(cfg.to_toml()) == cfg


@settings(max_examples=800, **BUDGET)
@given(base=st.booleans(), kw=config_kwargs(ALL_KEYS))
def test_from_dict_of_anything_gives_a_config_or_config_error(base, kw):
    """Also with ``derived`` and ``tau_requested`` (a damaged run file's config attribute)."""
    d = dict(RingConfig().to_dict(), **kw) if base else kw
    _config_or_error(lambda: RingConfig.from_dict(d))


@settings(max_examples=400, **BUDGET)
@given(kw=config_kwargs(), changes=config_kwargs())
def test_replace_with_anything_gives_a_config_or_config_error(kw, changes):
    cfg = _config_or_error(lambda: RingConfig(**kw))
    if cfg is not None:
        _config_or_error(lambda: cfg.replace(**changes))


TOML_VALUE = st.one_of(ANY_FLOAT, EDGE_FLOATS, ANY_INT, st.booleans(), st.text(max_size=6),
                       st.sampled_from(CHOICES), st.lists(st.integers(), max_size=2))


@settings(max_examples=500, **BUDGET)
@given(d=st.dictionaries(st.one_of(st.sampled_from(KEYS), st.text(max_size=4)),
                         st.one_of(TOML_VALUE, *(PLAUSIBLE[k] for k in ("n", "tau", "lx"))),
                         max_size=6),
       junk=st.text(max_size=30))
def test_toml_of_anything_gives_a_config_or_config_error(d, junk):
    text = tomli_w.dumps(d)
    _config_or_error(lambda: RingConfig.from_toml(text))
    _config_or_error(lambda: RingConfig.from_toml(junk + "\n"))


@settings(max_examples=600, **BUDGET)
@given(rh=st.floats(1e-2, 1e2), lx=st.floats(1e-2, 1e5), aspect=st.floats(0.01, 100.0),
       tau=st.floats(1e-6, 10.0), n=st.integers(1, 10**9),
       which=st.sampled_from(["n", "tau", "box", "lx", "ly"]))
def test_valid_ish_ranges_resolve_by_the_rule_with_finite_values(rh, lx, aspect, tau, n, which):
    full = dict(n=n, tau=tau, lx=lx, ly=lx * aspect)
    drop = ("lx", "ly") if which == "box" else (which,)
    cfg = _config_or_error(lambda: RingConfig(
        rh_ratio=rh, slab_thickness=1e3, **{k: v for k, v in full.items() if k not in drop}))
    if cfg is not None:
        assert cfg.derived == which


# --- the command line -------------------------------------------------------------------------


class FakeSimulation:
    """Stands in for Simulation in the CLI fuzz: records the config, runs nothing."""

    made: list = []

    def __init__(self, config, *args, **kwargs):
        FakeSimulation.made.append(config)

    def run(self, *args, **kwargs):
        return None


@pytest.fixture
def fake_run(monkeypatch):
    """``ringbox run`` up to the run itself: Simulation and the closing picture are fakes, and
    the machine has FUZZ_MEMORY."""
    import ringbox.cli
    import ringbox.core.simulation

    monkeypatch.setattr(ringbox.core.simulation, "Simulation", FakeSimulation)
    monkeypatch.setattr(ringbox.cli, "_finish", lambda *args, **kwargs: None)
    try:
        import ringbox.core.memory
    except ImportError:  # a checkout before the memory check: the tests then show why
        pass
    else:
        monkeypatch.setattr(ringbox.core.memory, "available_bytes", lambda: FUZZ_MEMORY)
    FakeSimulation.made = []
    return FakeSimulation


def _invoke_in(directory: Path, args):
    old = os.getcwd()
    os.chdir(directory)
    try:
        return CliRunner().invoke(cli, [str(a) for a in args])
    finally:
        os.chdir(old)


def _assert_error(result, *fragments):
    """Exit 2 and one error line on stderr, after at most the config's warning lines."""
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    lines = result.stderr.splitlines()
    assert lines and lines[-1].startswith("ringbox: error: ") and lines[-1].endswith("."), lines
    assert all(line.startswith("ringbox: warning: ") for line in lines[:-1]), lines
    for fragment in fragments:
        assert fragment in lines[-1], lines[-1]


FLOAT_FLAGS = ("--tau", "--epsilon", "--rh-ratio", "--lx", "--ly", "--orbits", "--sample-every",
               "--snapshot-every", "--checkpoint-every")
INT_FLAGS = ("--n", "--seed")
CHOICE_FLAGS = {"--gravity": GRAVITY_CHOICES, "--integrator": INTEGRATOR_CHOICES,
                "--restitution": RESTITUTION_CHOICES,
                "--gravity-precision": GRAVITY_PRECISION_CHOICES}
TYPED = st.one_of(ANY_FLOAT.map(repr), EDGE_FLOATS.map(repr), ANY_INT.map(str),
                  st.text(max_size=5), st.sampled_from(["nan", "inf", "-inf", "1e-320", "",
                                                        " ", "0x10", "1_000", "--n"]))


@st.composite
def command_lines(draw):
    args = []
    for flag in draw(st.lists(st.sampled_from(FLOAT_FLAGS + INT_FLAGS), unique=True,
                              max_size=5)):
        plausible = PLAUSIBLE[flag[2:].replace("-", "_")].map(str)
        args += [flag, draw(st.one_of(TYPED, plausible))]
    for flag, choices in CHOICE_FLAGS.items():
        if draw(st.booleans()):
            args += [flag, draw(st.one_of(st.sampled_from(choices), st.text(max_size=4)))]
    if draw(st.booleans()):
        args.append(draw(st.sampled_from(["--collisions", "--no-collisions"])))
    toml = draw(st.one_of(st.none(), st.dictionaries(
        st.sampled_from(KEYS), st.one_of(TOML_VALUE, PLAUSIBLE["n"]), max_size=4).map(
            tomli_w.dumps), st.text(max_size=20)))
    return args, toml


@settings(max_examples=250, **BUDGET)
@given(case=command_lines())
def test_any_command_line_runs_or_exits_2_with_one_line_and_writes_nothing(fake_run, case):
    args, toml = case
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        if toml is not None:
            (d / "cfg.toml").write_text(toml)
            args = ["cfg.toml", *args]
        made = len(fake_run.made)
        result = _invoke_in(d, ["run", *args, "-o", "out.h5"])
        if result.exit_code == 0:
            assert len(fake_run.made) == made + 1
            _assert_valid(fake_run.made[-1])
            assert all(line.startswith("ringbox: warning: ")
                       for line in result.stderr.splitlines()), result.stderr
        else:
            _assert_error(result)
            assert len(fake_run.made) == made  # refused before any simulation was made
            assert sorted(p.name for p in d.iterdir()) == (["cfg.toml"] if toml is not None
                                                            else [])


# --- the scripted cases of the issue --------------------------------------------------------

BIG = "1" + "0" * 400


@pytest.mark.parametrize("args, fragment", [
    (["--tau", "1e308", "--lx", "20", "--ly", "20"], "tau"),
    (["--lx", "1e200", "--ly", "1e200"], "1e+200"),
    (["--orbits", "1e308"], "orbits"),
    (["--sample-every", "1e-320"], "sample_every"),
    (["--snapshot-every", "1e-320"], "snapshot_every"),
    (["--checkpoint-every", "1e-320"], "checkpoint_every"),
    (["--rh-ratio", "1e308"], "rh_ratio"),
    (["--n", "100", "--lx", "1e-200"], "lx = 1e-200"),
    (["--n", BIG], "n must be"),
    (["--seed", BIG, "--n", "10", "--lx", "20"], "seed must be"),
    (["--tau", "nan"], "tau"),
    (["--lx", "inf"], "lx"),
    (["--sample-every", "1e308"], "sample_every"),  # NaN event times: orbits thrown away
    (["--sample-every", "1e-300"], "sample_every"),  # a hang
], ids=lambda v: " ".join(v) if isinstance(v, list) and len(" ".join(v)) < 40 else None)
def test_issue_command_lines_exit_2_with_one_line(fake_run, tmp_path, args, fragment):
    """Before: tracebacks (OverflowError, ZeroDivisionError), or a run that went ahead."""
    result = _invoke_in(tmp_path, ["run", *args, "-o", "x.h5"])
    _assert_error(result, fragment)
    assert list(tmp_path.iterdir()) == [] and fake_run.made == []


@pytest.mark.parametrize("text, fragment", [
    (f"n = {BIG}\n", "n must be"),
    (f"seed = {BIG}\n", "seed must be"),
    ("collision_sweeps = 9223372036854775808\n", "collision_sweeps"),  # collisions silently off
    ("collision_sweeps = 1000000000000\n", "collision_sweeps"),  # a hang
    ("q_init_min = 1e308\n", "q_init_min"),  # inf / NaN velocities
    ('integrator = "sei"\ndt_sei = 1e-300\n', "dt_sei"),  # a hang
    ("alpha = 1e-300\n", "alpha"),  # a hang
    ("tau = nan\n", "tau"),
    ("lx = inf\n", "lx"),
    ("a = " + "[" * 3000 + "]" * 3000 + "\n", "nests too deeply"),
], ids=["n 400 digits", "seed 400 digits", "sweeps 2**63", "sweeps 1e12", "q_init_min 1e308",
        "dt_sei 1e-300", "alpha 1e-300", "tau nan", "lx inf", "deep nesting"])
def test_issue_config_files_exit_2_with_one_line(fake_run, tmp_path, text, fragment):
    (tmp_path / "cfg.toml").write_text(text)
    result = _invoke_in(tmp_path, ["run", "cfg.toml", "-o", "x.h5"])
    _assert_error(result, fragment)
    assert [p.name for p in tmp_path.iterdir()] == ["cfg.toml"] and fake_run.made == []


@pytest.mark.parametrize("args", [
    ["--n", "1000000000", "--tau", "0.1"],
    ["--tau", "0.4", "--lx", "100000", "--ly", "100000"],
    ["--rh-ratio", "1000"],
], ids=["n 1e9", "box 1e5", "rh_ratio 1000"])
def test_states_that_cannot_fit_are_refused_before_anything_is_allocated(fake_run, tmp_path,
                                                                         args):
    """Before: the run allocated cell grids of petabytes (or N 1e9 particles) and died."""
    from ringbox.core import memory

    cfg = RingConfig(**{a[2:].replace("-", "_"): float(v) if "." in v or "e" in v else int(v)
                        for a, v in zip(args[::2], args[1::2], strict=True)})
    need = sum(memory.estimate(cfg).values())
    assert need > FUZZ_MEMORY
    result = _invoke_in(tmp_path, ["run", *args, "-o", "x.h5"])
    _assert_error(result, f"{need / GIB:.3g} GiB", f"{FUZZ_MEMORY / GIB:.3g} GiB")
    assert list(tmp_path.iterdir()) == [] and fake_run.made == []


def test_the_memory_check_is_made_by_initial_conditions_too(monkeypatch):
    """Simulation(cfg) draws its particles through initial_conditions: refused there first."""
    import ringbox.core.memory
    from ringbox.core.initial import initial_conditions

    monkeypatch.setattr(ringbox.core.memory, "available_bytes", lambda: 64 * 2**20)
    with pytest.raises(ConfigError, match="GiB of memory"):
        initial_conditions(RingConfig(n=100, lx=30.0))


def test_memory_check_takes_the_available_memory_it_is_given():
    from ringbox.core.memory import check_memory, estimate

    cfg = RingConfig(n=1000000000, tau=0.1)
    need = sum(estimate(cfg).values())
    assert check_memory(cfg, available=need) == need
    with pytest.raises(ConfigError) as e:
        check_memory(cfg, available=need / 2)
    assert f"{need / GIB:.3g} GiB" in str(e.value) and f"{need / 2 / GIB:.3g} GiB" in str(e.value)
    assert "particles" in str(e.value)  # the largest part is named


MEASURE = """
import ctypes, gc, json, sys, tempfile
from pathlib import Path
from ringbox.core.config import RingConfig
from ringbox.core.memory import PROCESS_BYTES, estimate
from ringbox.core.simulation import Simulation

def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024

cfg = RingConfig(**json.loads(sys.argv[1]))
d = Path(tempfile.mkdtemp())
Simulation(cfg).run(output=d / "warm.h5")  # every kernel compiled and loaded, at this size
gc.collect()
try:
    ctypes.CDLL("libc.so.6").malloc_trim(0)  # what the warm run freed, back to the system
except (OSError, AttributeError):
    pass
try:
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")  # VmHWM, the peak resident memory, counts from here
except OSError:
    print("null")
    sys.exit()
base = status("VmRSS")
Simulation(cfg).run(output=d / "run.h5")
print(json.dumps([status("VmHWM") - base, sum(estimate(cfg).values()) - PROCESS_BYTES]))
"""


@pytest.mark.parametrize("kw", [
    dict(n=40000, tau=0.4, integrator="sei", gravity="tree"),
    dict(n=40000, tau=0.4, integrator="hermite", gravity="none"),
], ids=["sei tree", "hermite"])
def test_the_memory_estimate_bounds_a_measured_run(kw):
    """The estimate (beyond the process) is at least the measured peak resident memory of a
    real run (the second of two in one process: no compiling in it) and at most 3 times it
    (docs/validation/input_bounds.md has the measurements)."""
    kw = dict(kw, orbits=0.002, sample_every=0.001)
    out = subprocess.run([sys.executable, "-c", MEASURE, json.dumps(kw)], capture_output=True,
                         text=True, timeout=300, check=True)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    if result is None:
        pytest.skip("/proc/self/clear_refs is not writable here: no peak to measure")
    measured, estimated = result
    assert measured <= estimated <= 3 * measured, (measured, estimated)


def test_initial_grid_is_capped_and_the_positions_do_not_change(monkeypatch):
    """A tall slab (slab_thickness 1e6) asked for 1e9 cells of 8 bytes; coarser cells give the
    very same positions (the overlap test is exact; cells only narrow the search)."""
    import numpy as np

    import ringbox.core.initial as initial

    tall = RingConfig(n=200, lx=30.0, slab_thickness=1e6)
    ncx, ncy, ncz = initial.initial_grid(tall)
    assert ncx * ncy * ncz <= max(initial.INITIAL_MAX_CELLS, initial.INITIAL_CELLS_PER_PARTICLE
                                  * tall.n)
    cfg = RingConfig(n=300, lx=30.0)
    full = initial.initial_grid(cfg)
    pos = initial.random_positions(cfg, np.random.Generator(np.random.PCG64(3)))
    monkeypatch.setattr(initial, "INITIAL_MAX_CELLS", 1)
    monkeypatch.setattr(initial, "INITIAL_CELLS_PER_PARTICLE", 1)
    coarse = initial.initial_grid(cfg)
    assert coarse[2] < full[2]
    again = initial.random_positions(cfg, np.random.Generator(np.random.PCG64(3)))
    assert np.array_equal(pos, again)


def _ringbox(*args, cwd, timeout=120, memory_limit=None):
    """A real ``ringbox`` process (for what a CliRunner cannot bound: a read that fills memory,
    an open that blocks)."""
    def limit():
        if memory_limit is not None:
            resource.setrlimit(resource.RLIMIT_AS, (memory_limit, memory_limit))

    return subprocess.run([sys.executable, "-m", "ringbox", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, preexec_fn=limit)


def _assert_process_error(proc, *fragments):
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("ringbox: error: "), \
        proc.stderr[-2000:]
    for fragment in fragments:
        assert fragment in proc.stderr


def test_run_dev_zero_is_refused_before_reading(tmp_path):
    """Before: read /dev/zero until memory ran out (here: a MemoryError traceback, exit 1,
    under a 3 GiB address-space limit)."""
    proc = _ringbox("run", "/dev/zero", cwd=tmp_path, memory_limit=3 * GIB)
    _assert_process_error(proc, "/dev/zero", "character device")
    assert list(tmp_path.iterdir()) == []


def test_run_of_a_pipe_or_a_huge_file_is_refused_without_waiting(tmp_path):
    """Before: open() of a pipe blocked until a writer came (here: the timeout)."""
    os.mkfifo(tmp_path / "pipe.toml")
    _assert_process_error(_ringbox("run", "pipe.toml", cwd=tmp_path, timeout=60), "pipe")
    with open(tmp_path / "big.toml", "w") as f:
        f.write("tau = 0.4\n" + "#" * (2 * 2**20) + "\n")
    result = CliRunner().invoke(cli, ["run", str(tmp_path / "big.toml")])
    _assert_error(result, "big.toml", "bytes")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.toml", "pipe.toml"]


def test_a_state_of_exabytes_is_refused_on_any_machine(tmp_path):
    """The memory check with this machine's own memory (no injection): n = 2**53 particles."""
    proc = _ringbox("run", "--n", 2**53, "--tau", "0.1", "-o", "x.h5", cwd=tmp_path,
                    memory_limit=3 * GIB)
    _assert_process_error(proc, "GiB of memory", "this machine has")
    assert list(tmp_path.iterdir()) == []


def test_rh_ratio_outside_the_sensible_range_warns_in_one_line(fake_run, tmp_path):
    result = _invoke_in(tmp_path, ["run", "--rh-ratio", "1.3", "--n", "100", "--lx", "30",
                                   "-o", "x.h5"])
    assert result.exit_code == 0, result.output
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("ringbox: warning: rh_ratio = 1.3 "), lines
    quiet = _invoke_in(tmp_path, ["run", "--rh-ratio", "0.82", "--n", "100", "--lx", "30",
                                  "-o", "y.h5"])
    assert quiet.exit_code == 0 and quiet.stderr == ""


def test_reproduce_fig4_n_zero_is_an_error(tmp_path):
    """Before: n = 0 was taken for "not given" and fig4 ran N 2460."""
    from ringbox.paper import experiments

    for n in (0, -1, experiments.FIG4_MIN_N - 1, 10**400):
        with pytest.raises(ConfigError, match="--n"):
            experiments.get("fig4", n=n)
    assert {r.config.n for r in experiments.get("fig4", n=experiments.FIG4_MIN_N).runs} == {
        experiments.FIG4_MIN_N}
    out = tmp_path / "fig4"
    result = CliRunner().invoke(cli, ["reproduce", "fig4", "--n", "0", "--no-run", "--out",
                                      str(out)])
    _assert_error(result, "--n must be")
    result = CliRunner().invoke(cli, ["reproduce", "table1", "--n", "0", "--no-run", "--out",
                                      str(out)])
    _assert_error(result, "--n does not apply to table1")
    assert list(tmp_path.iterdir()) == []
