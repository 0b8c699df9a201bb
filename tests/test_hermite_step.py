"""Hermite's step criteria: the paper's Eq. 10 and Aarseth's (hermite_step = "aarseth").

Known exactly: the Hermite interpolation's a2, a3 of a cubic; Aarseth's step of a free
epicycle, whose acceleration is harmonic (a2 = -a, a3 = -a1), is sqrt(eta) at every phase;
where |a| vanishes Eq. 10's step does, Aarseth's does not. Then the criterion in a run: the
self-gravitating pair converges as eta shrinks, and a run resumes bit for bit
(test_resume.py's "hermite-aarseth")."""

from __future__ import annotations

import math

import h5py
import numpy as np
import pytest
from test_hermite import PAIR_BOX, epicycle, pair_state

from ringbox import RingConfig, Simulation, open_run
from ringbox.core.config import ConfigError
from ringbox.core.integrators.hermite import aarseth_step, interpolated_derivatives


def test_interpolation_is_exact_for_a_cubic():
    rng = np.random.default_rng(1)
    c0, c1, c2, c3 = rng.normal(size=(4, 5, 3))
    h = 0.3

    def a(t):
        return c0 + c1 * t + c2 * t**2 + c3 * t**3

    def j(t):
        return c1 + 2 * c2 * t + 3 * c3 * t**2

    a2, a3 = interpolated_derivatives(a(0.0), j(0.0), a(h), j(h), h)
    np.testing.assert_allclose(a2, 2 * c2 + 6 * c3 * h, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(a3, 6 * c3, rtol=1e-11, atol=1e-11)


def test_aarseth_step_is_finite_where_the_acceleration_vanishes():
    a = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    a1 = np.array([[0.0, 2.0, 0.0], [1.0, 0.0, 0.0]])
    a2 = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    a3 = np.array([[0.0, 0.0, 3.0], [0.0, 0.0, 1.0]])
    eta = 0.02
    # particle 0: sqrt(eta (0 + 4) / (2 * 3 + 1)); particle 1: sqrt(eta (1 + 1) / (1 + 1))
    assert aarseth_step(eta, a, a1, a2, a3) == pytest.approx(math.sqrt(eta * 4 / 7), rel=1e-14)
    assert aarseth_step(eta, *np.zeros((4, 2, 3))) == math.inf  # nothing changes


def _free_run(hermite_step, orbits=0.5):
    p0, v0 = epicycle(0.0, 0.0)
    cfg = RingConfig(n=len(p0), lx=20.0, ly=20.0, gravity="none", collisions=False,
                     hermite_step=hermite_step, eta_aarseth=0.005, orbits=orbits, dt_max=1.0)
    return Simulation(cfg, pos=p0, vel=v0)


def test_aarseth_step_of_a_free_epicycle_is_sqrt_eta_at_every_phase():
    sim = _free_run("aarseth")
    eta = sim.config.eta_aarseth
    steps = [sim.timestep()]  # the first: Eq. 10's (no derivatives yet)
    assert sim.state.a2 is None
    for _ in range(40):
        sim.step(sim.timestep())
        steps.append(sim.timestep())
    assert sim.state.a2 is not None
    acc, jerk = sim.derivatives()
    # harmonic motion of unit frequency: a2 = -a, a3 = -a1, to the interpolation's errors,
    # O(h^2) for a2, O(h) for a3 (the step's mean third derivative), h = sqrt(eta) = 0.07
    np.testing.assert_allclose(sim.state.a2, -acc, atol=0.02 * np.abs(acc).max())
    np.testing.assert_allclose(sim.state.a3, -jerk, atol=0.1 * np.abs(jerk).max())
    assert steps[0] == pytest.approx(sim.config.alpha * min(
        np.linalg.norm(acc, axis=1)[np.linalg.norm(jerk, axis=1) > 0]
        / np.linalg.norm(jerk, axis=1)[np.linalg.norm(jerk, axis=1) > 0]), rel=0.5)
    np.testing.assert_allclose(steps[1:], math.sqrt(eta), rtol=0.03)


def _pair_error(eta, t_end=2.0):
    pos, vel = pair_state()
    ref = Simulation(RingConfig(n=2, lx=PAIR_BOX, ly=PAIR_BOX, collisions=False),
                     pos=pos, vel=vel)
    for _ in range(3200):
        ref.step(t_end / 3200)
    cfg = RingConfig(n=2, lx=PAIR_BOX, ly=PAIR_BOX, collisions=False, hermite_step="aarseth",
                     eta_aarseth=eta, dt_max=1.0)
    sim = Simulation(cfg, pos=pos, vel=vel)
    n = 0
    while sim.t < t_end * (1 - 1e-12):
        sim.step(min(sim.timestep(), t_end - sim.t))
        n += 1
    return max(np.abs(sim.pos - ref.pos).max(), np.abs(sim.vel - ref.vel).max()), n


def test_the_pair_converges_as_eta_shrinks_at_fourth_order_in_the_step():
    etas = (0.02, 0.005, 0.00125)  # each quarter halves the step: h ~ sqrt(eta)
    runs = [_pair_error(eta) for eta in etas]
    err = np.array([e for e, _ in runs])
    n = np.array([k for _, k in runs])
    assert np.all(n[1:] / n[:-1] > 1.8) and np.all(n[1:] / n[:-1] < 2.2), n
    order = np.log(err[:-1] / err[1:]) / np.log(n[1:] / n[:-1])
    assert np.all(order > 3.5), (err, n, order)


def test_the_checkpoint_carries_the_derivatives_and_an_eq10_run_none(tmp_path):
    for crit in ("aarseth", "eq10"):
        sim = _free_run(crit, orbits=0.05)
        sim.run(output=tmp_path / f"{crit}.h5")
        ck = open_run(tmp_path / f"{crit}.h5").checkpoint
        assert ("a2" in ck and "a3" in ck) == (crit == "aarseth")
        if crit == "aarseth":
            np.testing.assert_array_equal(ck["a2"], sim.state.a2)
            with h5py.File(tmp_path / f"{crit}.h5", "r") as f:  # self-describing
                assert f["checkpoint/a3"].attrs["units"] == b"r_h Omega^5"


@pytest.mark.parametrize(("key", "value", "fragment"), [
    ("hermite_step", "aarset", "hermite_step must be one of"),
    ("eta_aarseth", 0.0, "eta_aarseth must be"),
    ("eta_aarseth", 2.0, "eta_aarseth must be"),
])
def test_bad_criterion_input_is_a_config_error(key, value, fragment):
    with pytest.raises(ConfigError, match=fragment):
        RingConfig(**{key: value})


def test_a_sliver_step_carries_the_derivatives_on_instead_of_interpolating_rounding():
    sim = _free_run("aarseth")
    for _ in range(3):
        sim.step(sim.timestep())
    a2, a3 = sim.state.a2.copy(), sim.state.a3.copy()
    h = 1e-9 * sim.timestep()  # a landing step far below AARSETH_MIN_FRACTION of the criterion
    sim.step(h)
    np.testing.assert_array_equal(sim.state.a2, a2 + h * a3)
    np.testing.assert_array_equal(sim.state.a3, a3)
    sim.step(sim.timestep())  # a full step interpolates again
    assert not np.array_equal(sim.state.a3, a3)


def test_a_checkpoint_with_half_or_broken_derivatives_is_refused(tmp_path):
    from ringbox.core.state import State

    sim = _free_run("aarseth", orbits=0.05)
    sim.run(output=tmp_path / "a.h5")
    ck = open_run(tmp_path / "a.h5").checkpoint
    assert State.from_checkpoint(ck).a2 is not None
    with pytest.raises(ConfigError, match="holds a2 without a3"):
        State.from_checkpoint({k: v for k, v in ck.items() if k != "a3"})
    bad = dict(ck, a3=np.full_like(ck["a3"], np.nan))
    with pytest.raises(ConfigError, match=r"a3 array that is not \(5, 3\) finite"):
        State.from_checkpoint(bad)
