"""Restitution laws by name: each law's epsilon(v) against its formula written here, the cap at
1 and the floor; the config keys and their errors; and short runs whose timeseries column
mean_epsilon is the mean of the law at the impact speeds, those recomputed here by a reference
collision loop in Python."""

import math

import numba as nb
import numpy as np
import pytest

from ringbox import RingConfig, Simulation, open_run
from ringbox.core import simulation as simulation_module
from ringbox.core.collision_laws import (
    COLLISION_LAWS,
    BridgesRestitution,
    ConstantRestitution,
    PowerRestitution,
    make_law,
)
from ringbox.core.config import ConfigError
from ringbox.core.kernels.collisions import find_pairs
from ringbox.core.kernels.images import nearest_image
from ringbox.core.kernels.restitution import coefficient
from ringbox.core.state import State

SPEEDS = np.concatenate([np.geomspace(1e-6, 1e3, 400), [0.05, 0.02, 1.0]])


@nb.njit
def kernel_eps(law, speeds):
    """The kernel's coefficient at each impact speed (an approaching pair: vn = -speed)."""
    out = np.empty(speeds.shape[0])
    for k in range(speeds.shape[0]):
        out[k] = coefficient(law, -speeds[k])
    return out


def bridges(v, v_c, floor=0.0):
    return max(floor, min(1.0, (v / v_c) ** -0.234))


def power(v, v_c, p, floor=0.0):
    return max(floor, min(1.0, (v / v_c) ** -p))


CASES = [
    (ConstantRestitution(0.37), lambda v: 0.37),
    (ConstantRestitution(0.2, floor=0.5), lambda v: 0.5),
    (BridgesRestitution(0.05), lambda v: bridges(v, 0.05)),
    (BridgesRestitution(0.02, floor=0.4), lambda v: bridges(v, 0.02, 0.4)),
    (PowerRestitution(1.0, 0.5), lambda v: power(v, 1.0, 0.5)),
    (PowerRestitution(0.3, 1.0, floor=0.1), lambda v: power(v, 0.3, 1.0, 0.1)),
]


@pytest.mark.parametrize("k", range(len(CASES)))
def test_each_law_is_its_formula_with_the_cap_and_the_floor(k):
    law, formula = CASES[k]
    want = np.array([formula(v) for v in SPEEDS])
    got = kernel_eps(law.kernel_args(), SPEEDS)
    np.testing.assert_allclose(got, want, rtol=1e-15, atol=0)
    np.testing.assert_allclose(law.coefficient(-SPEEDS), want, rtol=1e-15, atol=0)
    assert np.all(got <= 1.0) and np.all(got >= getattr(law, "floor", 0.0))
    if not isinstance(law, ConstantRestitution):
        v_c, floor = law.v_c, law.floor
        assert np.all(got[SPEEDS <= v_c] == 1.0)  # the cap: no gain below v_c
        assert np.all(np.diff(got[np.argsort(SPEEDS)]) <= 0)  # never rises with speed
        if floor > 0:
            assert np.any(got == floor) and got[np.argmax(SPEEDS)] == floor
        else:
            assert got[np.argmax(SPEEDS)] < 0.5


def test_the_constant_law_packs_as_before():
    """[code 0, epsilon]: the kernel's constant branch and its bits are the paper's."""
    assert ConstantRestitution(0.5).kernel_args().tolist() == [0.0, 0.5]
    assert make_law(RingConfig(epsilon=0.3)).kernel_args().tolist() == [0.0, 0.3]
    assert make_law(RingConfig(epsilon=0.3, restitution_floor=0.6)).kernel_args().tolist() == [
        0.0, 0.6]


def test_laws_from_the_config():
    cfg = RingConfig(restitution="bridges", restitution_vc=0.27, restitution_floor=0.1)
    assert make_law(cfg) == BridgesRestitution(0.27, 0.1)
    cfg = RingConfig(restitution="power", restitution_vc=0.5, restitution_exponent=0.7)
    assert make_law(cfg) == PowerRestitution(0.5, 0.7, 0.0)
    assert make_law(cfg.replace(restitution_exponent=1.0)).exponent == 1.0
    # the power law's exponent defaults to Bridges'
    assert make_law(cfg.replace(restitution_exponent=0.234)).kernel_args()[2] == 0.234
    assert RingConfig().restitution_exponent == 0.234
    # the keys travel with the config: dict, TOML
    assert RingConfig.from_dict(cfg.to_dict()) == cfg
    assert RingConfig.from_toml(cfg.to_toml()) == cfg
    assert set(COLLISION_LAWS) == {"constant", "bridges", "power"}


ERRORS = [
    (dict(restitution="bridges"), r"restitution = 'bridges' needs restitution_vc.*0\.0077 "
                                  r"cm/s.*taken when the ring is given in SI"),
    (dict(restitution="power"), "restitution = 'power' needs restitution_vc"),
    (dict(restitution="bridges", restitution_vc=-0.1), "restitution_vc must be >= 0"),
    (dict(restitution="power", restitution_vc=math.inf), "restitution_vc must be finite"),
    (dict(restitution_vc=math.nan), "restitution_vc must be finite"),
    (dict(restitution_vc="fast"), "restitution_vc must be a number"),
    (dict(restitution="power", restitution_vc=1.0, restitution_exponent=0.0),
     r"restitution_exponent must be in \(0, 1\]"),
    (dict(restitution_exponent=1.5), r"restitution_exponent must be in \(0, 1\]"),
    (dict(restitution_floor=-0.1), r"restitution_floor must be in \[0, 1\]"),
    (dict(restitution_floor=1.2), r"restitution_floor must be in \[0, 1\]"),
    (dict(restitution="hertz"), "restitution must be one of constant, bridges, power"),
]


@pytest.mark.parametrize("k", range(len(ERRORS)))
def test_config_errors_are_one_sentence(k):
    inputs, pattern = ERRORS[k]
    with pytest.raises(ConfigError, match=pattern) as info:
        RingConfig(**inputs)
    text = str(info.value)
    assert text.endswith(".") and "\n" not in text
    assert ". " not in text.replace("et al. ", "")  # one sentence


def test_the_run_command_takes_the_law_by_name(tmp_path):
    from click.testing import CliRunner

    from ringbox.cli import cli

    out = CliRunner().invoke(cli, ["run", "--restitution", "bridges", "-o",
                                   str(tmp_path / "r.h5")])
    assert out.exit_code == 2
    assert "ringbox: error: restitution = 'bridges' needs restitution_vc" in out.output
    assert not (tmp_path / "r.h5").exists()


def test_the_run_command_takes_the_laws_parameters(tmp_path):
    """--restitution-vc, --restitution-exponent and --restitution-floor reach the run file's
    config, and a bad one is one line, exit 2."""
    from click.testing import CliRunner

    from ringbox import open_run
    from ringbox.cli import cli

    out = tmp_path / "p.h5"
    res = CliRunner().invoke(cli, ["run", "--n", "40", "--lx", "20", "--ly", "20",
                                   "--integrator", "sei", "--orbits", "0.004",
                                   "--restitution", "power", "--restitution-vc", "0.3",
                                   "--restitution-exponent", "0.5",
                                   "--restitution-floor", "0.1", "-o", str(out)])
    assert res.exit_code == 0, res.output
    cfg = open_run(out).config
    assert (cfg["restitution"], cfg["restitution_vc"], cfg["restitution_exponent"],
            cfg["restitution_floor"]) == ("power", 0.3, 0.5, 0.1)
    bad = CliRunner().invoke(cli, ["run", "--restitution", "power", "--restitution-vc", "0.3",
                                   "--restitution-floor", "2", "-o", str(tmp_path / "b.h5")])
    assert bad.exit_code == 2 and "restitution_floor must be in [0, 1]" in bad.output
    assert not (tmp_path / "b.h5").exists()


# --- runs ---------------------------------------------------------------------------------------

def reference_resolve(pos, vel, lx, ly, offset, diameter, eps_of):
    """The collision loop in Python (equal spheres, one sweep), in the kernel's order: the
    impact speeds met and the epsilons the law gives them."""
    pos, vel = pos.copy(), vel.copy()
    pairs, _ = find_pairs(pos, lx, ly, offset, diameter)
    eps_list = []
    for i, j in pairs:
        dx, dy, dvy, _k = nearest_image(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1],
                                        vel[j, 1] - vel[i, 1], lx, ly, 1 / lx, 1 / ly, offset)
        d = np.array([dx, dy, pos[j, 2] - pos[i, 2]])
        r = np.sqrt(d @ d)
        if r > diameter or r == 0:
            continue
        n = d / r
        vn = np.array([vel[j, 0] - vel[i, 0], dvy, vel[j, 2] - vel[i, 2]]) @ n
        if vn >= 0:
            continue
        eps = eps_of(abs(vn))
        eps_list.append(eps)
        vel[i] += 0.5 * (1 + eps) * vn * n
        vel[j] -= 0.5 * (1 + eps) * vn * n
        pos[i] -= 0.5 * (diameter - r) * n
        pos[j] += 0.5 * (diameter - r) * n
    return pos, vel, eps_list


RUN_LAWS = {
    "constant": (dict(epsilon=0.45), lambda v: 0.45),
    "bridges": (dict(restitution_vc=0.5), lambda v: bridges(v, 0.5)),
    "power": (dict(restitution_vc=0.8, restitution_exponent=0.6, restitution_floor=0.3),
              lambda v: power(v, 0.8, 0.6, 0.3)),
}


@pytest.mark.parametrize("law", sorted(RUN_LAWS))
def test_a_short_run_records_the_mean_epsilon_of_its_impacts(law, tmp_path, monkeypatch):
    extra, eps_of = RUN_LAWS[law]
    cfg = RingConfig(n=150, tau=0.8, seed=4, integrator="sei", gravity="none",
                     restitution=law, v_init=3.0, sample_every=0.004, collision_checks=1,
                     **extra)
    kernel = simulation_module.resolve_collisions
    steps = []  # per step: the reference's epsilons

    def checked(pos, vel, lx, ly, offset, diameter, law_args, sweeps, eps_sum, backtrack):
        assert backtrack == 0.0  # Eqs. 8-9, as the reference does
        ref_pos, ref_vel, eps_list = reference_resolve(pos, vel, lx, ly, offset, diameter, eps_of)
        out = kernel(pos, vel, lx, ly, offset, diameter, law_args, sweeps, eps_sum, backtrack)
        assert out[0] == len(eps_list)
        np.testing.assert_allclose(vel, ref_vel, rtol=0, atol=1e-12)
        np.testing.assert_allclose(pos, ref_pos, rtol=0, atol=1e-12)
        assert eps_sum[0] == pytest.approx(sum(eps_list), rel=1e-13, abs=0)
        steps.append(eps_list)
        return out

    monkeypatch.setattr(simulation_module, "resolve_collisions", checked)
    sim = Simulation(cfg)
    run = sim.run(orbits=0.02, output=tmp_path / "run.h5")
    ts = run.timeseries
    assert run.config["restitution"] == law
    per_row = ts.n_steps[1:] - ts.n_steps[:-1]  # steps between rows
    assert sum(per_row) == len(steps)
    bounds = np.concatenate([[0], np.cumsum(per_row)])
    hit = 0
    floor = cfg.restitution_floor
    speeds_seen = []
    for row in range(1, ts.n_rows):
        eps = [e for s in steps[bounds[row - 1]:bounds[row]] for e in s]
        assert ts.n_collisions[row] == len(eps)
        if eps:
            hit += 1
            assert ts.mean_epsilon[row] == pytest.approx(np.mean(eps), rel=1e-12)
            assert floor <= ts.mean_epsilon[row] <= 1.0
            speeds_seen += eps
        else:
            assert math.isnan(ts.mean_epsilon[row])
    assert hit >= 3
    assert math.isnan(ts.mean_epsilon[0])  # the first row: no impacts before it
    if law != "constant":  # the impact speeds span the law's range: eps really varies
        assert max(speeds_seen) - min(speeds_seen) > 0.05


def test_mean_epsilon_resumes_bit_for_bit_and_old_checkpoints_read_zero(tmp_path):
    cfg = RingConfig(n=120, tau=0.8, seed=6, integrator="sei", gravity="none",
                     restitution="bridges", restitution_vc=0.5, sample_every=0.005,
                     checkpoint_every=0.01)
    whole = Simulation(cfg).run(orbits=0.03, output=tmp_path / "whole.h5").timeseries
    Simulation(cfg).run(orbits=0.015, output=tmp_path / "part.h5")
    resumed = Simulation.resume(tmp_path / "part.h5").run(orbits=0.03).timeseries
    assert np.array_equal(whole.mean_epsilon, resumed.mean_epsilon, equal_nan=True)
    assert np.nansum(whole.mean_epsilon) > 0
    ck = open_run(tmp_path / "part.h5").checkpoint
    assert "eps_since_sample" in ck
    old = {k: v for k, v in ck.items() if k != "eps_since_sample"}
    assert State.from_checkpoint(old).eps_since_sample == 0.0
    with pytest.raises(ConfigError, match="non-finite values .*eps_since_sample"):
        State.from_checkpoint({**ck, "eps_since_sample": math.nan})
