"""RingConfig: resolution of (n, tau, lx, ly), validation, and the dict / TOML round trips."""

import dataclasses
import json
import math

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


@pytest.mark.parametrize("method", [dict(gravity="tree", integrator="sei"),
                                    dict(gravity="direct", integrator="hermite")])
def test_float32_gravity_only_with_direct_sei(method):
    """float32 pair maths exists for the SEI kick's direct kernel only; elsewhere it is an
    error naming the combination, not a silent float64 run."""
    with pytest.raises(ConfigError, match="gravity_precision = float32") as e:
        RingConfig(gravity_precision="float32", **method)
    assert method["gravity"] in str(e.value) and method["integrator"] in str(e.value)
    assert RingConfig(gravity_precision="float32", gravity="direct",
                      integrator="sei").gravity_precision == "float32"
