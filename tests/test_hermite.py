"""Order and exactness of the Hermite integrator, run through ``Simulation.step`` at fixed h.

1. A self-gravitating pair (gravity="direct") at its mutual Hill radius, where tides and
   Coriolis matter as much as the pair's gravity: global error at a fixed end time for
   h, h/2, h/4, h/8 falls by 2^4.
2. Free epicycles (gravity="none"): the step of a linear system solved implicitly is the
   (2,2) Pade approximant R(z) = (1 + z/2 + z^2/12) / (1 - z/2 + z^2/12) of exp(z); at the
   epicyclic eigenvalues z = +-i h it has |R| = 1 and phase 2 atan((h/2) / (1 - h^2/12)),
   which lags h by h^5/720. So the numerical orbit is the exact one with the epicyclic phase
   t replaced by n theta(h) (worked out by hand below), and the error is 4th order.
3. ``Simulation.derivatives`` (full acceleration of Eq. 2 and its jerk) against Hill's
   equations and a finite difference along the integrated orbit.
"""

import math

import numba
import numpy as np
import pytest

from ringbox.core.config import RingConfig
from ringbox.core.simulation import Simulation

SHEAR = 1.5
GM = 1.5


# --- 1. the self-gravitating pair ---------------------------------------------------------------

PAIR_BOX = 200.0  # images 200 r_h away: their pull, 1.5 / 200^2 ~ 4e-5, is smooth and small


@pytest.fixture
def one_thread():
    """Two particles: the parallel kernel's thread start-up would dominate (milliseconds a call
    on a loaded machine); results do not depend on the thread count (test_gravity.py)."""
    saved = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(saved)


def pair_state(r=1.0):
    """Two particles a Hill radius apart, with the speed of a circular Kepler orbit of the pair
    (total mass 3) about each other, at the box centre, plus a small vertical motion; full
    velocities (shear included). Alone, they would circle at r = 1; the tide and Coriolis
    terms, as strong as their gravity here, pull them apart to r ~ 3 by t = 2."""
    vc = math.sqrt(2 * GM / r)
    pos = np.array([[-r / 2, 0.0, 0.01], [r / 2, 0.0, -0.01]])
    vel = np.array([[0.0, -vc / 2, 0.02], [0.0, vc / 2, -0.02]])
    vel[:, 1] -= SHEAR * pos[:, 0]
    return pos, vel


def run_pair(n_steps, t_end, gravity="direct"):
    pos, vel = pair_state()
    cfg = RingConfig(n=2, lx=PAIR_BOX, ly=PAIR_BOX, gravity=gravity, collisions=False)
    sim = Simulation(cfg, pos=pos, vel=vel)
    h = t_end / n_steps
    sep = []
    for _ in range(n_steps):
        sim.step(h)
        sep.append(np.linalg.norm(sim.pos[1] - sim.pos[0]))
    return sim, np.array(sep)


def test_pair_converges_at_fourth_order(one_thread):
    t_end = 2.0  # about half the pair's Kepler period 2 pi sqrt(1 / 3) = 3.6
    ns = [50, 100, 200, 400]
    ref, sep = run_pair(3200, t_end)
    # the problem is not degenerate: the pair stays near the centre, far from the faces (the
    # images are 200 r_h away), and both the Hill terms and the gravity shape the orbit
    assert np.abs(ref.pos[:, :2]).max() < 5.0
    assert sep.min() > 0.9 and sep[-1] > 2.0  # Kepler alone would keep r = 1
    free, _ = run_pair(400, t_end, gravity="none")
    assert np.abs(free.pos - ref.pos).max() > 1.0  # without gravity it ends far elsewhere
    err = []
    for n in ns:
        sim, _ = run_pair(n, t_end)
        assert sim.t == pytest.approx(t_end, rel=1e-12)
        err.append(max(np.abs(sim.pos - ref.pos).max(), np.abs(sim.vel - ref.vel).max()))
    err = np.array(err)
    order = np.log2(err[:-1] / err[1:])
    assert np.all(np.abs(order - 4.0) < 0.2), (err, order)
    assert err[-1] < 1e-9


def test_pair_richardson_order(one_thread):
    """The same without a reference: |x_h - x_h/2| shrinks 16-fold per halving."""
    t_end = 2.0
    xs = [run_pair(n, t_end)[0].pos for n in (50, 100, 200, 400)]
    diff = np.array([np.abs(a - b).max() for a, b in zip(xs, xs[1:], strict=False)])
    order = np.log2(diff[:-1] / diff[1:])
    assert np.all(np.abs(order - 4.0) < 0.2), (diff, order)


# --- 2. free epicycles: 4th order, and exactly the Pade step --------------------------------------

LX = LY = 20.0
B = np.array([9.0, -8.5, 0.5, -9.7, 4.0])
E = np.array([2.0, 3.0, 1.0, 1.2, 0.0])
PHI = np.array([0.3, 1.7, 0.0, 2.5, 0.0])
YC = np.array([1.0, -5.0, 3.0, -9.0, 2.0])
INC = np.array([0.5, 0.0, 0.2, 0.3, 1.5])
PSI = np.array([0.1, 0.0, 1.0, 3.0, 0.7])


def epicycle(t, theta):
    """The free orbit of Hill's equations (see test_epicycle.py for the derivation), with the
    epicyclic phase theta in place of t: theta = t is the exact solution."""
    c, s = np.cos(theta - PHI), np.sin(theta - PHI)
    pos = np.column_stack([B + E * c, YC - SHEAR * B * t - 2 * E * s, INC * np.cos(theta - PSI)])
    vel = np.column_stack([-E * s, -SHEAR * B - 2 * E * c, -INC * np.sin(theta - PSI)])
    k = np.floor((pos[:, 0] + LX / 2) / LX)  # into the box, the rule of docs/design.md
    pos[:, 0] -= k * LX
    pos[:, 1] += k * SHEAR * LX * t
    vel[:, 1] += k * SHEAR * LX
    pos[:, 1] = (pos[:, 1] + LY / 2) % LY - LY / 2
    return pos, vel


def pade_phase(h):
    """Phase of R(i h), R the (2,2) Pade approximant of exp."""
    return 2.0 * math.atan((h / 2) / (1.0 - h * h / 12.0))


def run_free(h, t_end):
    p0, v0 = epicycle(0.0, 0.0)
    cfg = RingConfig(n=len(B), lx=LX, ly=LY, gravity="none", collisions=False)
    sim = Simulation(cfg, pos=p0, vel=v0)
    n = round(t_end / h)
    for _ in range(n):
        sim.step(h)
    return sim, n


def box_err(p, q):
    d = p - q
    d[:, 1] -= LY * np.round(d[:, 1] / LY)
    return np.abs(d).max()


def test_pade_phase_expansion():
    """The lag of the Pade phase is h^5/720 to leading order (the basis of the estimates)."""
    for h in (0.1, 0.05, 0.02):
        assert h - pade_phase(h) == pytest.approx(h**5 / 720, rel=h * h)


# dyadic steps and end time: sim.t = n h exactly, so no time rounding enters the comparison
@pytest.mark.parametrize("h", [2.0**-3, 2.0**-4, 2.0**-5])
def test_free_step_is_the_pade_approximant(h):
    """After n steps the state is the exact orbit with epicyclic phase n pade_phase(h):
    amplitudes, guiding centres and the shear drift exact, only the phase lags.

    To 5e-11: rounding in the corrector (the same 6x6 inverse every step) moves x by ~1e-15
    per step, systematically, and y then drifts by 1.5 dx t (measured 2e-11 at h = 2^-5;
    1.6e-10 at h = 2^-7, 4096 steps), against a lag of 2.5e-7 at h = 2^-5."""
    t_end = 32.0
    sim, n = run_free(h, t_end)
    assert sim.t == t_end
    p_pade, v_pade = epicycle(t_end, n * pade_phase(h))
    assert box_err(sim.pos, p_pade) < 5e-11
    assert np.abs(sim.vel - v_pade).max() < 5e-11
    # while the exact orbit is off by the accumulated lag, far more than the tolerance (so the
    # prediction is sharp), and by at most 2 e_max lag (y has amplitude 2 e, e_max = 3)
    p_exact, _ = epicycle(t_end, t_end)
    lag = t_end - n * pade_phase(h)
    assert box_err(p_pade, p_exact) > 1000 * 5e-11
    assert box_err(sim.pos, p_exact) <= 2 * 3.0 * abs(lag) * 1.0001 + 1e-12


def test_free_epicycle_error_is_fourth_order():
    t_end = 32.0
    err = []
    for h in (2.0**-3, 2.0**-4, 2.0**-5):
        sim, _ = run_free(h, t_end)
        p_exact, v_exact = epicycle(t_end, t_end)
        err.append(max(box_err(sim.pos, p_exact), np.abs(sim.vel - v_exact).max()))
    err = np.array(err)
    order = np.log2(err[:-1] / err[1:])
    assert np.all(np.abs(order - 4.0) < 0.1), (err, order)


# --- 3. derivatives ---------------------------------------------------------------------------

def test_derivatives_are_hill_plus_gravity_and_its_rate(one_thread):
    """acc = (2 vy + 3 x, -2 vx, -z) + pair gravity (by hand); jerk = d acc/dt along the
    orbit, by a fourth-order central difference of acc over single steps of +-dt, +-2 dt
    (each step's own error, O(dt^5), is far below the difference's)."""
    pos, vel = pair_state()
    cfg = RingConfig(n=2, lx=PAIR_BOX, ly=PAIR_BOX, gravity="direct", collisions=False)
    sim = Simulation(cfg, pos=pos, vel=vel)
    acc, jerk = sim.derivatives()
    r = pos[1] - pos[0]
    g = GM * r / np.linalg.norm(r) ** 3
    hill = np.column_stack([2 * vel[:, 1] + 3 * pos[:, 0], -2 * vel[:, 0], -pos[:, 2]])
    np.testing.assert_allclose(acc, hill + [g, -g], rtol=0, atol=1e-13)
    dt = 1e-3
    samples = {}
    for s in (-2, -1, 1, 2):
        other = Simulation(cfg, pos=pos, vel=vel)
        other.step(s * dt)
        samples[s] = other.derivatives()[0]
    fd = (8 * (samples[1] - samples[-1]) - (samples[2] - samples[-2])) / (12 * dt)
    np.testing.assert_allclose(fd, jerk, rtol=0, atol=1e-9 * np.abs(jerk).max())
