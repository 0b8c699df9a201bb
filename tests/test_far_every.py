"""SEI's multiple time steps (far_every > 1): the near sum against a brute force, the split
against the solver's own field, the changeover's smoothness, second order in the far kick's
interval, the config's refusals, and bit-for-bit resume from a checkpoint inside a cycle."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from ringbox import RingConfig, Simulation, open_run
from ringbox.core.box import ShearingBox
from ringbox.core.config import ConfigError
from ringbox.core.gravity import make_gravity
from ringbox.core.gravity.split import NEAR_INNER_FRACTION, NearFarSplit
from ringbox.core.kernels import near

R_OUT = 3.0
R_IN = NEAR_INNER_FRACTION * R_OUT


def _changeover(r, r_in, r_out):
    """K(r) in numpy, from its definition."""
    y = np.clip((r - r_in) / (r_out - r_in), 0.0, 1.0)
    k = 1.0 - (10 * y**3 - 15 * y**4 + 6 * y**5)
    return np.where(r >= r_out, 0.0, k)


def _brute_near(pos, box, t, w, r_in, r_out):
    """The near sum over every pair, through the box's own nearest image (box.displacement)."""
    zeros = np.zeros_like(pos)
    d, _dv, _k = box.displacement(pos[:, None, :], pos[None, :, :], zeros[:, None, :],
                                  zeros[None, :, :], t)
    r = np.linalg.norm(d, axis=-1)
    np.fill_diagonal(r, np.inf)
    return np.einsum("ij,ijk->ik", _changeover(r, r_in, r_out) * w[None, :] / r**3, d)


def _dense_state(n=900, lx=30.0, ly=24.0, seed=3):
    rng = np.random.default_rng(seed)
    pos = np.column_stack([rng.uniform(-lx / 2, lx / 2, n), rng.uniform(-ly / 2, ly / 2, n),
                           rng.normal(0.0, 0.5, n)])
    return pos, ShearingBox(lx, ly)


@pytest.mark.parametrize("t", [0.0, 0.37, 5.1])
def test_the_near_sum_is_the_brute_force_sum_with_unequal_weights(t):
    pos, box = _dense_state()
    w = np.random.default_rng(1).uniform(0.5, 2.0, len(pos)) * 1e-3
    acc = np.empty_like(pos)
    near.near_acc(pos, *box.kernel_args(t), R_IN, R_OUT, w, acc)
    ref = _brute_near(pos, box, t, w, R_IN, R_OUT)
    assert np.abs(ref).max() > 0
    np.testing.assert_allclose(acc, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_the_near_sum_takes_pairs_across_the_sheared_radial_faces():
    box = ShearingBox(30.0, 24.0)
    t = 0.37
    offset = box.offset(t)
    # i just inside x = +lx/2, j just inside -lx/2, at the y of i's image there
    pos = np.array([[14.5, 0.0, 0.0], [-14.5, 0.0 + offset - 24.0, 0.2]])
    pos[1, 1] = box.wrap_y(pos[1, 1])
    acc = np.empty_like(pos)
    near.near_acc(pos, *box.kernel_args(t), R_IN, R_OUT, np.ones(2), acc)
    ref = _brute_near(pos, box, t, np.ones(2), R_IN, R_OUT)
    assert np.abs(ref[0, 0]) > 0.1  # the pair is 1 r_h apart through the face
    np.testing.assert_allclose(acc, ref, rtol=1e-12)


def test_the_near_sum_is_the_same_for_any_thread_count():
    pos, box = _dense_state(n=3000, lx=60.0, ly=50.0)
    w = np.full(len(pos), 1e-3)
    out = []
    before = numba.get_num_threads()
    try:
        for threads in sorted({1, numba.config.NUMBA_NUM_THREADS}):
            numba.set_num_threads(threads)
            acc = np.empty_like(pos)
            near.near_acc(pos, *box.kernel_args(0.2), R_IN, R_OUT, w, acc)
            out.append(acc)
    finally:
        numba.set_num_threads(before)
    assert all(np.array_equal(out[0], a) for a in out)


def test_the_changeover_is_one_inside_zero_outside_and_twice_smooth():
    r = np.linspace(R_IN, R_OUT, 2001)
    k = np.array([near.changeover(x, R_IN, R_OUT) for x in r])
    assert k[0] == 1.0 and k[-1] == 0.0 and np.all(np.diff(k) <= 0)
    np.testing.assert_allclose(k, _changeover(r, R_IN, R_OUT), atol=1e-15)
    h = r[1] - r[0]
    d1 = np.gradient(k, h)
    d2 = np.gradient(d1, h)
    # value, slope and curvature vanish at both ends (continuous with the constants outside)
    assert abs(d1[0]) < 1e-2 and abs(d1[-1]) < 1e-2
    assert abs(d2[1]) < 0.1 * np.abs(d2).max() and abs(d2[-2]) < 0.1 * np.abs(d2).max()
    assert near.changeover(R_IN - 1e-9, R_IN, R_OUT) == 1.0
    assert near.changeover(R_OUT + 1e-9, R_IN, R_OUT) == 0.0


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_near_plus_far_is_the_solvers_own_field(precision):
    cfg = RingConfig(n=900, lx=30.0, ly=24.0, tau=None, integrator="sei", far_every=4,
                     gravity_precision=precision)
    pos, box = _dense_state(n=cfg.n, lx=cfg.lx, ly=cfg.ly)
    solver = make_gravity(cfg, box)
    split = NearFarSplit(cfg, solver)
    t = 0.9
    total = solver.acc(pos, np.zeros_like(pos), t)
    parts = split.near(pos, t) + split.far(pos, np.zeros_like(pos), t)
    np.testing.assert_allclose(parts, total, rtol=0, atol=1e-12 * np.abs(total).max())
    # the self-gravity pulls no particle system along: the near part alone sums to zero
    assert np.abs(split.near(pos, t).sum(axis=0)).max() < 1e-13 * np.abs(total).max() * cfg.n


def _pair_config(**kw):
    return RingConfig(n=2, lx=40.0, ly=40.0, tau=None, integrator="sei", collisions=False,
                      **kw)


def _pair_end(far_every, dt, orbits=0.25):
    """Two particles 6 r_h apart (beyond near_radius: all of their pull is far), stepped with
    the far kick every far_every steps of dt."""
    cfg = _pair_config(far_every=far_every, dt_sei=dt, orbits=orbits)
    pos = np.array([[-3.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    vel = np.array([[0.0, 4.5, 0.3], [0.0, -4.5, -0.3]])
    sim = Simulation(cfg, pos, vel)
    for _ in range(round(orbits * 2 * np.pi / dt)):
        sim.step(dt)
    return sim.state.pos.copy()


def test_the_far_kick_is_second_order_in_its_interval():
    dt = 2 * np.pi / 1000
    exact = _pair_end(1, dt / 8)  # the plain SEI step, 8 times smaller
    errors = [np.abs(_pair_end(k, dt) - exact).max() for k in (4, 8, 16)]
    assert errors[0] > 0
    orders = np.log2(np.array(errors[1:]) / np.array(errors[:-1]))
    assert np.all(orders > 1.7), (errors, orders)


def test_far_every_one_is_the_plain_step():
    cfg = RingConfig(n=300, lx=25.0, ly=25.0, tau=None, integrator="sei")
    a = Simulation(cfg)
    b = Simulation(cfg.replace(far_every=1, near_radius=2.0))
    for _ in range(5):
        a.step(cfg.dt_sei)
        b.step(cfg.dt_sei)
    assert np.array_equal(a.state.vel, b.state.vel)


@pytest.mark.parametrize("kw, words", [
    (dict(integrator="hermite", far_every=4), "integrator = sei"),
    (dict(integrator="sei", gravity="none", far_every=4), "has none"),
    (dict(integrator="sei", far_every=4, near_radius=9.0), "a third of the box"),
    (dict(integrator="sei", far_every=0), "far_every must be"),
    (dict(integrator="sei", far_every=4, near_radius=-1.0), "near_radius must be"),
])
def test_the_config_refuses_a_split_it_cannot_take(kw, words):
    with pytest.raises(ConfigError, match=words):
        RingConfig(n=300, lx=25.0, ly=25.0, tau=None, **kw)


def test_a_split_run_resumes_bit_for_bit_from_inside_a_cycle(tmp_path):
    # checkpoints every 50 steps, cycles of 8: the checkpoint falls on step 2 of a cycle
    cfg = RingConfig(n=600, lx=30.0, ly=30.0, tau=None, rh_ratio=0.82, integrator="sei",
                     far_every=8, orbits=0.1, checkpoint_every=0.05, snapshot_every=0.05)
    Simulation(cfg).run(output=tmp_path / "whole.h5")
    Simulation(cfg).run(orbits=0.05, output=tmp_path / "half.h5")
    half = open_run(tmp_path / "half.h5")
    assert half.checkpoint["n_steps"] % 8 == 2 and np.isfinite(half.checkpoint["far_kick_t"])
    Simulation.resume(tmp_path / "half.h5").run(orbits=0.1)
    a, b = open_run(tmp_path / "whole.h5"), open_run(tmp_path / "half.h5")
    assert np.array_equal(a.checkpoint["pos"], b.checkpoint["pos"])
    assert np.array_equal(a.checkpoint["vel"], b.checkpoint["vel"])
    assert a.checkpoint["far_kick_t"] == b.checkpoint["far_kick_t"]
    assert b.ring_config().far_every == 8


def test_the_command_line_takes_far_every_and_says_what_it_refuses(tmp_path):
    from click.testing import CliRunner

    from ringbox.cli import cli

    tiny = ["run", "--n", "60", "--lx", "25", "--ly", "25", "--orbits", "0.02", "--rh-ratio",
            "0.82", "--integrator", "sei"]
    path = tmp_path / "split.h5"
    ok = CliRunner().invoke(cli, [*tiny, "--far-every", "4", "--near-radius", "2.5", "-o",
                                  str(path)], catch_exceptions=False)
    assert ok.exit_code == 0, ok.output
    cfg = open_run(path).ring_config()
    assert (cfg.far_every, cfg.near_radius) == (4, 2.5)
    bad = CliRunner().invoke(cli, [*tiny, "--integrator", "hermite", "--far-every", "4", "-o",
                                   str(tmp_path / "bad.h5")], catch_exceptions=False)
    assert bad.exit_code == 2 and "integrator = sei" in bad.stderr


@pytest.mark.parametrize("method", ["direct32+far8", "tree32+far8", "tree+far4"])
def test_the_bench_names_a_split_method_as_its_config_does(method):
    from ringbox.tools import bench

    inputs = bench.method_inputs("sei", method)
    assert inputs["far_every"] == int(method.rsplit("far", 1)[1])
    _, cfg = bench.case_config(1600, **inputs)
    assert bench.method_label(cfg) == method
