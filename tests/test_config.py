"""RingConfig: resolution of (n, tau, lx, ly), validation, and the dict / TOML round trips."""

import dataclasses
import json
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ringbox.core.config import ConfigError, RingConfig


def area_p(rh_ratio):
    return math.pi / (2 * rh_ratio) ** 2


# --- resolution -------------------------------------------------------------------------------


def test_defaults_resolve_to_the_design_example():
    cfg = RingConfig()
    assert cfg == RingConfig(tau=0.4, epsilon=0.5, rh_ratio=0.82, lx=68.3, ly=68.3, seed=1,
                             gravity="direct", collisions=True, integrator="hermite")
    assert (cfg.lx, cfg.ly, cfg.derived, cfg.tau_requested) == (68.3, 68.3, "n", 0.4)
    assert isinstance(cfg.n, int)
    assert cfg.n == round(0.4 * 68.3**2 / area_p(0.82))
    assert cfg.tau == pytest.approx(cfg.n * area_p(0.82) / 68.3**2, rel=1e-14)


def test_table1_n_and_box_give_the_papers_tau():
    for tau, n in [(0.1, 400), (0.4, 1600), (0.6, 2400)]:
        cfg = RingConfig(n=n, lx=68.3, ly=68.3)
        assert cfg.derived == "tau" and cfg.tau_requested is None
        assert cfg.tau == pytest.approx(tau, rel=0.01)


def test_tau_given_rounds_n_and_records_actual_tau():
    cfg = RingConfig(tau=1.2, rh_ratio=0.675, lx=240, ly=260)
    assert cfg.n == round(1.2 * 240 * 260 / area_p(0.675))
    assert cfg.tau_requested == 1.2
    assert cfg.tau == pytest.approx(cfg.n * area_p(0.675) / (240 * 260), rel=1e-14)
    assert abs(cfg.tau - 1.2) <= 0.5 * area_p(0.675) / (240 * 260)


def test_tiny_tau_still_gives_one_particle():
    assert RingConfig(tau=1e-9).n == 1


def test_one_side_makes_a_square_box():
    assert (RingConfig(lx=50).ly, RingConfig(ly=50).lx) == (50.0, 50.0)
    cfg = RingConfig(n=1000, ly=40)
    assert (cfg.lx, cfg.derived) == (40.0, "tau")


def test_n_and_tau_derive_the_box():
    cfg = RingConfig(n=1600, tau=0.4)
    assert cfg.derived == "box" and cfg.lx == cfg.ly
    assert cfg.lx**2 == pytest.approx(1600 * area_p(0.82) / 0.4, rel=1e-14)
    assert cfg.tau == 0.4
    cfg = RingConfig(n=1600, tau=0.4, lx=50)
    assert cfg.derived == "ly" and cfg.lx == 50
    assert cfg.lx * cfg.ly == pytest.approx(1600 * area_p(0.82) / 0.4, rel=1e-14)
    cfg = RingConfig(n=1600, tau=0.4, ly=None, lx=None)
    assert cfg.derived == "box"
    assert RingConfig(n=1600, tau=0.4, ly=50, lx=None).derived == "lx"


def test_explicit_none_means_derive():
    assert RingConfig(n=None, tau=0.5).derived == "n"
    assert RingConfig(n=None).derived == "n"  # tau falls back to its default
    assert RingConfig(n=1000, tau=None).derived == "tau"


def test_over_determined():
    with pytest.raises(ConfigError, match="Over-determined") as e:
        RingConfig(n=1600, tau=0.4, lx=68.3, ly=68.3)
    for key in ("n", "tau", "lx", "ly"):
        assert f"{key} = " in str(e.value)


@pytest.mark.parametrize(
    "kwargs",
    [dict(lx=None), dict(ly=None, n=1000), dict(lx=None, tau=0.3), dict(n=None, tau=None),
     dict(tau=None)],
)
def test_under_determined(kwargs):
    with pytest.raises(ConfigError, match="Under-determined"):
        RingConfig(**kwargs)


def test_properties():
    cfg = RingConfig(n=1000, lx=50, ly=40, rh_ratio=0.5)
    assert (cfg.r_p, cfg.mass, cfg.area) == (1.0, 1.5, 2000.0)
    assert cfg.sigma == pytest.approx(1000 * 1.5 / 2000)
    assert cfg.filling_factor == pytest.approx(1000 * (4 / 3) * math.pi / (2000 * 20))


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        RingConfig().tau = 0.3


# --- validation -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "key, value",
    [("epsilon", 1.5), ("epsilon", -0.1), ("rh_ratio", 0.0), ("lx", -1.0), ("n", 0),
     ("seed", -1), ("gravity", "pm"), ("integrator", "leapfrog"), ("alpha", 0.0),
     ("dt_max", -1.0), ("eta_coll", 1.0), ("eta_coll", 0.0), ("collision_sweeps", 0),
     ("tree_theta", -0.1), ("tree_theta", 1.5), ("gravity_precision", "float16"),
     ("slab_thickness", 2.0), ("max_filling", 0.5), ("max_filling", 0.0), ("v_init", -1.0),
     ("q_init_min", -1.0), ("orbits", 0.0), ("sample_every", 0.0), ("snapshot_every", -1.0),
     ("checkpoint_every", 0.0), ("tau", -0.1), ("tau", float("nan")), ("lx", float("inf"))],
)
def test_out_of_range(key, value):
    with pytest.raises(ConfigError) as e:
        RingConfig(**{key: value})
    msg = str(e.value)
    assert key in msg and repr(value) in msg


@pytest.mark.parametrize(
    "key, value",
    [("n", True), ("tau", False), ("epsilon", "0.5"), ("n", 1600.5), ("seed", 1.5),
     ("collisions", 1), ("collisions", "yes"), ("collision_sweeps", 2.5), ("lx", [1, 2])],
)
def test_wrong_type(key, value):
    with pytest.raises(ConfigError) as e:
        RingConfig(**{key: value})
    assert key in str(e.value)


def test_integral_float_n_is_an_int():
    cfg = RingConfig(n=1600.0)
    assert cfg.n == 1600 and type(cfg.n) is int


def test_overfull_slab_names_both_numbers_and_the_fix():
    cfg = RingConfig(tau=3.0, rh_ratio=0.675, lx=60, ly=60, max_filling=0.49)
    with pytest.raises(ConfigError) as e:
        RingConfig(tau=3.0, rh_ratio=0.675, lx=60, ly=60, max_filling=0.1)
    msg = str(e.value)
    assert f"{cfg.filling_factor:.4g}" in msg and "0.1" in msg
    assert "slab_thickness" in msg and "tau" in msg


def test_box_needs_three_diameters():
    with pytest.raises(ConfigError, match="diameters"):
        RingConfig(lx=2.0, ly=50.0, n=1)
    RingConfig(lx=3.0 / 0.82 + 1e-9, ly=50.0, n=1)  # just over 3 diameters


def test_cold_start_cannot_meet_q_init_min():
    with pytest.raises(ConfigError, match="v_init"):
        RingConfig(v_init=0.0)
    assert RingConfig(v_init=0.0, q_init_min=0.0).v_init == 0.0


# --- dict, TOML, replace ----------------------------------------------------------------------

EXAMPLES = [
    dict(),
    dict(n=1600, lx=68.3, ly=68.3),
    dict(n=1600, tau=0.4),
    dict(n=1600, tau=0.4, lx=50),
    dict(n=1600, tau=0.4, ly=50),
    dict(tau=1.2, rh_ratio=0.675, lx=240, ly=260, epsilon=0.4, gravity="tree", seed=7,
         collisions=False, integrator="sei", alpha=0.02, orbits=3.5),
]


@pytest.mark.parametrize("kwargs", EXAMPLES)
def test_dict_round_trip(kwargs):
    cfg = RingConfig(**kwargs)
    d = cfg.to_dict()
    assert set(d) == {f.name for f in dataclasses.fields(RingConfig)}
    assert RingConfig.from_dict(json.loads(json.dumps(d))) == cfg


@pytest.mark.parametrize("kwargs", EXAMPLES)
def test_toml_round_trip(kwargs, tmp_path):
    cfg = RingConfig(**kwargs)
    text = cfg.to_toml()
    assert "derived" not in text and "tau_requested" not in text
    assert RingConfig.from_toml(text) == cfg
    path = tmp_path / "run.toml"
    path.write_text(text)
    assert RingConfig.from_toml(path) == cfg
    assert RingConfig.from_toml(str(path)) == cfg


def test_toml_leaves_out_the_derived_quantity():
    assert "\nn = " not in "\n" + RingConfig(tau=0.3).to_toml()
    text = RingConfig(n=1600, tau=0.4).to_toml()
    assert "lx" not in text and "ly" not in text


def test_from_dict_accepts_inputs_only():
    assert RingConfig.from_dict({"n": 1600, "lx": 68.3}) == RingConfig(n=1600, lx=68.3)


def test_unknown_keys():
    with pytest.raises(ConfigError, match="'taus'"):
        RingConfig.from_dict({"taus": 0.4})
    with pytest.raises(ConfigError, match="'Lx'") as e:
        RingConfig.from_toml("Lx = 60.0\n")
    assert "valid keys" in str(e.value) and "lx" in str(e.value)
    with pytest.raises(ConfigError, match="'derived'"):
        RingConfig.from_toml('derived = "n"\n')


def test_bad_toml():
    with pytest.raises(ConfigError, match="epsilon"):
        RingConfig.from_toml('epsilon = "half"\n')
    with pytest.raises(ConfigError, match="TOML"):
        RingConfig.from_toml("tau = = 1\n")
    with pytest.raises(ConfigError, match="nowhere.toml"):
        RingConfig.from_toml("nowhere.toml")
    assert RingConfig.from_toml("") == RingConfig()


def test_replace():
    cfg = RingConfig(tau=0.4)
    assert cfg.replace(tau=0.6) == RingConfig(tau=0.6)  # n is derived again
    assert cfg.replace(epsilon=0.3) == RingConfig(tau=0.4, epsilon=0.3)
    assert cfg.replace(rh_ratio=1.0).n == RingConfig(tau=0.4, rh_ratio=1.0).n
    assert cfg.replace(n=2000) == RingConfig(n=2000, lx=68.3, ly=68.3)
    assert cfg.replace(lx=100) == RingConfig(tau=0.4, lx=100, ly=68.3)
    by_n = RingConfig(n=1600, lx=68.3, ly=68.3)
    assert by_n.replace(tau=0.2) == RingConfig(tau=0.2, lx=68.3, ly=68.3)
    assert by_n.replace(n=800) == RingConfig(n=800, lx=68.3, ly=68.3)
    assert by_n.replace(lx=100) == RingConfig(n=1600, lx=100, ly=68.3)  # tau stays derived
    by_ly = RingConfig(n=1600, tau=0.4, lx=50)
    assert by_ly.replace(lx=60) == RingConfig(n=1600, tau=0.4, lx=60)
    assert by_ly.replace(ly=60) == RingConfig(tau=0.4, lx=50, ly=60)
    assert by_n.replace(n=800, tau=0.2) == RingConfig(n=800, tau=0.2)
    assert by_n.replace(n=800, tau=0.2, lx=40) == RingConfig(n=800, tau=0.2, lx=40)
    assert by_n.replace(lx=None, n=800, tau=0.2) == RingConfig(n=800, tau=0.2, ly=68.3)
    with pytest.raises(ConfigError, match="'bogus'"):
        cfg.replace(bogus=1)


@settings(max_examples=60, deadline=None)
@given(
    rh_ratio=st.floats(0.5, 1.2),
    lx=st.floats(20, 300),
    aspect=st.floats(0.3, 3),
    tau=st.floats(0.01, 2.0),
    which=st.sampled_from(["n", "tau", "box", "lx", "ly"]),
)
def test_round_trips_for_any_derivation(rh_ratio, lx, aspect, tau, which):
    ly = lx * aspect
    n = max(1, round(tau * lx * ly / area_p(rh_ratio)))
    full = dict(n=n, tau=tau, lx=lx, ly=ly)
    drop = ("lx", "ly") if which == "box" else (which,)
    kwargs = {k: v for k, v in full.items() if k not in drop}
    try:
        cfg = RingConfig(rh_ratio=rh_ratio, **kwargs)
    except ConfigError as e:
        assert "diameters" in str(e)  # a derived box too small for a tiny n
        return
    assert cfg.derived == which
    assert cfg.tau == pytest.approx(cfg.n * area_p(rh_ratio) / (cfg.lx * cfg.ly), rel=1e-12)
    assert RingConfig.from_dict(cfg.to_dict()) == cfg
    assert RingConfig.from_toml(cfg.to_toml()) == cfg
    assert cfg.replace() == cfg


@pytest.mark.parametrize("method", [dict(gravity="tree", integrator="hermite"),
                                    dict(gravity="direct", integrator="hermite"),
                                    dict(gravity="none", integrator="sei")])
def test_float32_gravity_only_with_sei_and_a_float32_solver(method):
    """float32 pair maths exists for the SEI kick's direct and tree kernels only; elsewhere it
    is an error naming the combination, not a silent float64 run."""
    with pytest.raises(ConfigError, match="gravity_precision = float32") as e:
        RingConfig(gravity_precision="float32", **method)
    assert method["gravity"] in str(e.value) and method["integrator"] in str(e.value)
    for gravity in ("direct", "tree"):
        assert RingConfig(gravity_precision="float32", gravity=gravity,
                          integrator="sei").gravity_precision == "float32"


# --- bounds: every value a user can type (issue 11; docs/validation/input_bounds.md) ----------

HUGE_INT = 10**400


@pytest.mark.parametrize("kwargs", [
    dict(tau=1e308, lx=20.0, ly=20.0), dict(lx=1e200, ly=1e200), dict(rh_ratio=1e308),
    dict(rh_ratio=5e-324), dict(rh_ratio=1e-200), dict(n=100, lx=1e-200), dict(n=HUGE_INT),
    dict(seed=HUGE_INT), dict(n=-HUGE_INT), dict(tau=HUGE_INT), dict(lx=HUGE_INT, tau=2**64),
    dict(n=2**53 + 1, lx=1e6), dict(n=1600, tau=1e300),
    dict(n=1600, tau=0.4, lx=1e-300), dict(n=10**15, tau=1e-300, lx=1e300),
    dict(n=1, lx=1e300, ly=1e300, slab_thickness=1e300),
    dict(n=1, tau=1e-320), dict(n=1, tau=1e-320, rh_ratio=1e-100, lx=1e200),  # lx, ly inf
], ids=lambda kw: repr(kw) if len(repr(kw)) < 80 else "a 400-digit value")
def test_derived_values_that_overflow_or_divide_by_zero_are_config_errors(kwargs):
    """Before: OverflowError or ZeroDivisionError, or a config accepted with lx inf."""
    with pytest.raises(ConfigError) as e:
        RingConfig(**kwargs)
    assert str(e.value).endswith(".") and "\n" not in str(e.value)
    assert len(str(e.value)) < 400  # a 400-digit integer is shown shortened


@pytest.mark.parametrize("key, value", [("tau", math.nan), ("lx", math.inf), ("ly", -math.inf),
                                        ("epsilon", math.nan), ("orbits", math.inf)])
def test_non_finite_inputs_are_refused_on_every_path(key, value):
    """RingConfig(**kw), from_dict (a resolved dict and inputs only), replace, from_toml."""
    with pytest.raises(ConfigError, match=key):
        RingConfig(**{key: value})
    with pytest.raises(ConfigError, match=key):
        RingConfig.from_dict({key: value})
    with pytest.raises(ConfigError, match=key):
        RingConfig.from_dict(dict(RingConfig().to_dict(), derived="", **{key: value}))
    with pytest.raises(ConfigError, match=key):
        RingConfig().replace(**{key: value})
    literal = "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    with pytest.raises(ConfigError, match=key):
        RingConfig.from_toml(f"{key} = {literal}\n")


def test_every_derived_value_is_finite_and_in_range():
    for kwargs in (dict(n=1, lx=4.0, ly=4.0), dict(n=2**40, tau=1e-3),
                   dict(tau=1e-9, lx=5.0), dict(rh_ratio=1e-3, n=1, lx=3e3 + 1)):
        cfg = RingConfig(**kwargs)
        for x in (cfg.tau, cfg.lx, cfg.ly, cfg.r_p, cfg.area, cfg.sigma, cfg.filling_factor):
            assert math.isfinite(x) and x > 0


def test_seed_is_bounded_and_round_trips(tmp_path):
    """numpy takes any seed; the run file stores it as an int64, so < 2**63."""
    from ringbox import Simulation, open_run

    top = 2**63 - 1
    cfg = RingConfig(seed=top, n=20, lx=20.0, orbits=0.001, sample_every=0.001)
    assert RingConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))).seed == top
    assert RingConfig.from_toml(cfg.to_toml()).seed == top
    run = Simulation(cfg).run(output=tmp_path / "seed.h5")
    assert open_run(run.path).ring_config() == cfg
    for bad in (2**63, HUGE_INT, float(2**63)):
        with pytest.raises(ConfigError, match="seed"):
            RingConfig(seed=bad)


def test_collision_sweeps_cannot_overflow_the_kernel():
    """2**63 sweeps wrapped to a negative int64 in the kernel: collisions silently off."""
    from ringbox.core.config import MAX_COLLISION_SWEEPS

    assert RingConfig(collision_sweeps=MAX_COLLISION_SWEEPS).collision_sweeps == 1000
    for bad in (9223372036854775808, 10**12, MAX_COLLISION_SWEEPS + 1):
        with pytest.raises(ConfigError, match="collision_sweeps") as e:
            RingConfig(collision_sweeps=bad)
        assert str(MAX_COLLISION_SWEEPS) in str(e.value)


def test_q_init_min_cannot_make_infinite_velocities():
    with pytest.raises(ConfigError, match="q_init_min"):
        RingConfig(q_init_min=1e308)
    with pytest.raises(ConfigError, match="v_init"):
        RingConfig(v_init=1e308)


def test_initial_velocities_stay_finite_or_are_a_config_error():
    """A valid config whose Q-raised velocities would square to inf (a tiny, dense box)."""
    from ringbox.core.initial import initial_conditions

    cfg = RingConfig(rh_ratio=5e99, n=1, lx=1e-99, ly=1e-99)
    with pytest.raises(ConfigError, match="initial velocities"):
        initial_conditions(cfg)


@pytest.mark.parametrize("kwargs, key", [
    (dict(integrator="sei", dt_sei=1e-300), "dt_sei"),
    (dict(alpha=1e-300), "alpha"),
    (dict(eta_coll=1e-300), "eta_coll"),
    (dict(dt_max=1e-300), "dt_max"),
    (dict(sample_every=1e-300), "sample_every"),
    (dict(snapshot_every=1e-320), "snapshot_every"),
    (dict(checkpoint_every=5e-324), "checkpoint_every"),
    (dict(collision_sweeps=1000000000000), "collision_sweeps"),
], ids=lambda v: v if isinstance(v, str) else None)
def test_inputs_that_would_hang_the_run_are_refused(kwargs, key):
    """Before: accepted, and the run never ended (t + h == t, or 1e12 sweeps a step)."""
    with pytest.raises(ConfigError, match=key):
        RingConfig(**kwargs)


def test_the_step_bound_counts_the_steps_of_the_run():
    from ringbox.core.config import MAX_STEPS
    from ringbox.core.units import T_ORBIT

    orbits = 10.0
    edge = orbits * T_ORBIT / MAX_STEPS  # the shortest step that keeps the run to MAX_STEPS
    RingConfig(integrator="sei", orbits=orbits, dt_sei=edge * 1.001, sample_every=1.0)
    with pytest.raises(ConfigError, match="steps"):
        RingConfig(integrator="sei", orbits=orbits, dt_sei=edge * 0.999, sample_every=1.0)
    with pytest.raises(ConfigError, match="dt_max"):
        RingConfig(orbits=orbits, dt_max=edge * 0.999, sample_every=1.0)
    # the unused step of the other integrator is not held to it
    RingConfig(integrator="sei", orbits=orbits, dt_max=edge * 0.5)


def test_a_cadence_must_be_longer_than_the_slack():
    from ringbox.core import cadence
    from ringbox.core.units import T_ORBIT

    for orbits in (1e-6, 0.05, 10.0, 1e5):
        shortest = cadence.min_every(orbits)
        spacing = shortest * T_ORBIT / cadence.slack(orbits * T_ORBIT)
        assert spacing == pytest.approx(cadence.MIN_SPACING_SLACKS, rel=1e-12)
        RingConfig(orbits=orbits, sample_every=shortest * 1.001)
        with pytest.raises(ConfigError, match="too short"):
            RingConfig(orbits=orbits, sample_every=shortest * 0.999)


def test_a_huge_cadence_gives_finite_event_times():
    """--sample-every 1e308: 0 * inf = NaN as the first event time; the run lost its orbits."""
    from ringbox.core import cadence
    from ringbox.core.config import MAX_ORBITS

    with pytest.raises(ConfigError, match="sample_every"):
        RingConfig(sample_every=1e308)
    cfg = RingConfig(sample_every=MAX_ORBITS)
    for i in (0, 1, cadence.next_index(0.0, cfg.sample_every)):
        assert math.isfinite(cadence.event_time(i, cfg.sample_every))


def test_rh_ratio_warns_outside_the_sensible_range():
    import warnings

    from ringbox.core.config import RH_RATIO_SENSIBLE, RingboxWarning

    lo, hi = RH_RATIO_SENSIBLE
    for rh in (0.3, lo * 0.99, hi * 1.01, 1.5):
        with pytest.warns(RingboxWarning, match="rh_ratio"):
            RingConfig(rh_ratio=rh, n=100, lx=30.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RingboxWarning)
        for rh in (lo, 0.675, 0.82, 1.0, hi):  # the paper's runs, and the edges
            RingConfig(rh_ratio=rh, n=100, lx=30.0)
        with pytest.raises(ConfigError):  # an invalid config does not warn first
            RingConfig(rh_ratio=2.0, n=0)


def test_from_dict_takes_only_a_mapping():
    for bad in ([("tau", 0.4)], "tau = 0.4", 3, None):
        with pytest.raises(ConfigError, match="mapping"):
            RingConfig.from_dict(bad)
    with pytest.raises(ConfigError, match="Unknown"):
        RingConfig.from_dict({1: 2})


def test_from_toml_refuses_what_is_not_a_small_regular_file(tmp_path):
    """/dev/zero was read until memory ran out; a pipe would block."""
    import os

    from ringbox.core.config import MAX_CONFIG_BYTES

    with pytest.raises(ConfigError, match="character device"):
        RingConfig.from_toml(Path("/dev/zero"))
    with pytest.raises(ConfigError, match="directory"):
        RingConfig.from_toml(tmp_path)
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * MAX_CONFIG_BYTES + "\ntau = 0.4\n")
    with pytest.raises(ConfigError, match="bytes"):
        RingConfig.from_toml(big)
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match="pipe"):
        RingConfig.from_toml(fifo)
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b"# \xe9\ntau = 0.4\n")
    with pytest.raises(ConfigError, match="UTF-8"):
        RingConfig.from_toml(latin)
    with pytest.raises(ConfigError, match="nests too deeply"):
        RingConfig.from_toml("a = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ConfigError, match="TOML text or a path"):
        RingConfig.from_toml(42)
    with pytest.raises(ConfigError):
        RingConfig.from_toml("bad\x00name.toml")
