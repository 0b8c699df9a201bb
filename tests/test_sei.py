"""The symplectic epicyclic integrator (integrator="sei"), run through ``Simulation``.

1. Without gravity the drift is the exact solution of Hill's equations: free epicycles and
   vertical oscillations are exact to round-off for ANY step (down to 13 steps an orbit, where
   Hermite's phase lag would leave 3e-2), across the shearing-periodic boundaries.
2. With gravity the DKD step is time-symmetric: h then -h returns to the start to round-off,
   and second order: the error of a self-gravitating pair falls 4-fold per halving of h.
3. Symplectic: the Jacobi integral of a bound pair oscillates at O(h^2) with no secular drift.
4. Collisions and boundaries as for Hermite: collisions happen, overlaps stay within what one
   step's approach allows, and the timeseries' dt is the fixed step.
Also parametrised over both integrators: test_epicycle.py (free orbits through the boundaries,
the run loop) and test_resume.py (stop and resume bit for bit, the CLI's resume).
"""

import math

import numba
import numpy as np
import pytest
from test_epicycle import LX, LY, analytic, box_error, to_box
from test_hermite import PAIR_BOX, pair_state

from ringbox import RingConfig, Simulation
from ringbox.core.box import peculiar
from ringbox.core.config import ConfigError
from ringbox.core.kernels.epicycle import drift

GM = 1.5


@pytest.fixture
def one_thread():
    """Few particles: thread start-up would dominate; results do not depend on it."""
    saved = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(saved)


# --- 1. the drift is exact ----------------------------------------------------------------------


def free_sim(**kw):
    p0, v0, _ = analytic(0.0)
    p0, v0, _ = to_box(p0, v0, 0.0)
    cfg = RingConfig(n=len(p0), lx=LX, ly=LY, gravity="none", collisions=False,
                     integrator="sei", **kw)
    return Simulation(cfg, pos=p0, vel=v0)


# dyadic steps: sim.t, a running sum of h, is then exact, so the analytic orbit is compared at
# the very time the boundary shifts used (with h = 2 pi / 1000, sim.t drifts by ~1e-11 in 10^4
# additions, and a crossing particle's y by 1.5 lx that, 3e-10)
@pytest.mark.parametrize("h", [2.0**-1, 2.0**-4, 2.0**-7])
def test_free_epicycles_exact_for_any_step(h):
    """t = 64 (10 orbits) of the epicycles of test_epicycle.py (guiding centres near the
    faces, so dozens of radial crossings), to 1e-10 at every 8 time units whatever the step:
    the error is round-off, not truncation (Hermite's Pade phase lag at h = 0.5, 13 steps an
    orbit, would leave 2 e t h^5 / (720 h) ~ 3e-2)."""
    sim = free_sim()
    worst = 0.0
    for k in range(1, 9):
        for _ in range(round(8 / h)):
            sim.step(h)
        assert sim.t == 8.0 * k
        pa, va, _ = to_box(*analytic(sim.t)[:2], sim.t)
        worst = max(worst, box_error(sim.pos, pa), np.abs(sim.vel - va).max())
    print(f"h = {h}: worst {worst:.2e}")
    assert worst < 1e-10, worst


def test_vertical_oscillation_exact():
    """z'' = -z: z = A cos(t - psi) after 10 orbits of 7-step orbits (h near 0.9), with x, y
    on circular orbits (no epicycle) kept exactly circular."""
    a = np.array([0.5, 1.0, 2.0, 0.0])
    psi = np.array([0.0, 1.0, 2.5, 0.3])
    xs = np.array([-3.0, 0.0, 2.0, 4.0])
    pos = np.column_stack([xs, np.zeros(4), a * np.cos(-psi)])
    vel = np.column_stack([np.zeros(4), -1.5 * xs, -a * np.sin(-psi)])
    x, v = pos.copy(), vel.copy()
    h = 2 * math.pi / 7
    for _ in range(70):
        drift(x, v, h)
    t = 70 * h
    np.testing.assert_allclose(x[:, 2], a * np.cos(t - psi), rtol=0, atol=1e-13)
    np.testing.assert_allclose(v[:, 2], -a * np.sin(t - psi), rtol=0, atol=1e-13)
    np.testing.assert_allclose(x[:, 0], xs, rtol=0, atol=1e-13)
    np.testing.assert_allclose(v[:, 0], 0.0, rtol=0, atol=1e-13)
    np.testing.assert_allclose(v[:, 1], -1.5 * xs, rtol=0, atol=1e-13)
    np.testing.assert_allclose(x[:, 1], -1.5 * xs * t, rtol=0, atol=1e-12)


def test_run_loop_lands_on_cadences_with_exact_orbits(tmp_path):
    """The real loop with the fixed step: snapshots at their exact times, on the analytic
    orbit; the timeseries' dt column is dt_sei."""
    dt = 2 * math.pi / 300
    sim = free_sim(dt_sei=dt)
    run = sim.run(orbits=1.0, output=tmp_path / "sei.h5", snapshot_every=0.25,
                  sample_every=0.1, checkpoint_every=0.5)
    np.testing.assert_allclose(run.snapshot_times, np.arange(5) * math.pi / 2, atol=1e-12)
    for snap in run.iter_snapshots():
        pa, va, _ = to_box(*analytic(snap.t)[:2], snap.t)
        assert box_error(snap.pos, pa) < 1e-11
        assert np.abs(snap.vel - va).max() < 1e-11
    ts = run.timeseries
    assert np.all(ts.dt[1:] == dt)
    # 300 steps an orbit land on every 0.1-orbit sample after exactly 30 steps
    assert list(np.diff(ts.n_steps)) == [30] * 10


# --- 2. reversibility and order with gravity ----------------------------------------------------


def test_time_reversible_with_gravity_and_boundaries(one_thread):
    """40 particles in a 12 x 12 box, gravity on, no collisions: 50 steps of h then 50 of -h
    return to the start to round-off, though the particles move by several r_h and cross the
    faces."""
    rng = np.random.default_rng(3)
    n, side = 40, 12.0
    pos = rng.uniform(-side / 2, side / 2, (n, 3)) * [1, 1, 0.2]
    vel = rng.normal(0, 1.0, (n, 3))
    vel[:, 1] -= 1.5 * pos[:, 0]
    cfg = RingConfig(n=n, lx=side, ly=side, gravity="direct", collisions=False,
                     integrator="sei")
    sim = Simulation(cfg, pos=pos, vel=vel)
    start_pos, start_vel = sim.pos.copy(), sim.vel.copy()
    h = 0.02
    crossed = 0
    for _ in range(50):
        x_prev = sim.pos[:, 0].copy()
        sim.step(h)
        crossed += int(np.sum(np.abs(sim.pos[:, 0] - x_prev) > side / 2))
    moved = np.abs(sim.pos - start_pos).max()
    for _ in range(50):
        sim.step(-h)
    assert crossed > 0 and moved > 1.0
    assert abs(sim.t) < 1e-15
    assert np.abs(sim.pos - start_pos).max() < 1e-11
    assert np.abs(sim.vel - start_vel).max() < 1e-11
    # one step without the reversal is far from the start (the test can fail)
    sim.step(h)
    assert np.abs(sim.pos - start_pos).max() > 1e-3


def run_pair(n_steps, t_end, **kw):
    pos, vel = pair_state()
    cfg = RingConfig(n=2, lx=PAIR_BOX, ly=PAIR_BOX, gravity="direct", collisions=False,
                     integrator="sei", **kw)
    sim = Simulation(cfg, pos=pos, vel=vel)
    h = t_end / n_steps
    for _ in range(n_steps):
        sim.step(h)
    return sim


def test_pair_converges_at_second_order(one_thread):
    """The self-gravitating pair of test_hermite.py (tides, Coriolis and the pair's gravity
    all shape its orbit) to t = 2: error against h / 64 falls by 2^2 per halving."""
    t_end = 2.0
    ref = run_pair(6400, t_end)
    err = []
    for n in (50, 100, 200, 400):
        sim = run_pair(n, t_end)
        err.append(max(np.abs(sim.pos - ref.pos).max(), np.abs(sim.vel - ref.vel).max()))
    err = np.array(err)
    order = np.log2(err[:-1] / err[1:])
    assert np.all(np.abs(order - 2.0) < 0.1), (err, order)


def jacobi(sim):
    """Jacobi integral of Hill's equations with the pair's potential (a sum over particles of
    v^2/2 - 3 x^2/2 + z^2/2, minus G m / r)."""
    x, v = sim.pos, sim.vel
    r = np.linalg.norm(x[1] - x[0])
    return float(np.sum(0.5 * np.sum(v * v, axis=1) - 1.5 * x[:, 0] ** 2 + 0.5 * x[:, 2] ** 2)
                 - GM / r)


def bound_pair():
    """A pair half a Hill radius apart on a circular mutual orbit (period 2 pi sqrt(r^3 / 3)
    = 1.28), retrograde: deep inside the Hill sphere, bound."""
    r = 0.5
    vc = math.sqrt(2 * GM / r)
    pos = np.array([[-r / 2, 0.0, 0.0], [r / 2, 0.0, 0.0]])
    vel = np.array([[0.0, vc / 2, 0.0], [0.0, -vc / 2, 0.0]])
    vel[:, 1] -= 1.5 * pos[:, 0]
    return pos, vel


def jacobi_error(h, t_end):
    pos, vel = bound_pair()
    cfg = RingConfig(n=2, lx=PAIR_BOX, ly=PAIR_BOX, gravity="direct", collisions=False,
                     integrator="sei")
    sim = Simulation(cfg, pos=pos, vel=vel)
    e0 = jacobi(sim)
    n = round(t_end / h)
    de = np.empty(n)
    sep = np.empty(n)
    for k in range(n):
        sim.step(h)
        de[k] = jacobi(sim) - e0
        sep[k] = np.linalg.norm(sim.pos[1] - sim.pos[0])
    return de / abs(e0), sep


def test_jacobi_integral_bounded(one_thread):
    """Over 5 orbits (25 mutual periods) the relative Jacobi error of the bound pair stays
    bounded: its largest excursion in the last fifth is no larger than in the first fifth
    (no secular drift, as for a symplectic map), and it is O(h^2): 4-fold smaller at h/2."""
    t_end = 5 * 2 * math.pi
    de, sep = jacobi_error(0.02, t_end)
    assert sep.max() < 1.0  # still bound at the end
    fifth = len(de) // 5
    first, last = np.abs(de[:fifth]).max(), np.abs(de[-fifth:]).max()
    assert last < 1.1 * first, (first, last)
    assert 1e-6 < np.abs(de).max() < 1e-2
    de2, _ = jacobi_error(0.01, t_end)
    ratio = np.abs(de).max() / np.abs(de2).max()
    assert 3.6 < ratio < 4.4, ratio


# --- 4. collisions --------------------------------------------------------------------------


def test_collisions_happen_and_overlaps_stay_shallow(tmp_path):
    """A dense run (tau ~ 0.5) with collisions: they happen (over 100 in 0.1 orbit) and the
    deepest overlap is within one step's approach: a pair resolved (or apart) at the end of a
    step closes by at most 2 u_max dt in the next, u_max the largest peculiar speed (taken
    over the snapshots, every 0.01 orbit; the ring cools from its start, so the first counts)."""
    cfg = RingConfig(n=400, lx=30.0, ly=30.0, integrator="sei", orbits=0.1,
                     sample_every=0.01, checkpoint_every=0.1, snapshot_every=0.01)
    run = Simulation(cfg).run(output=tmp_path / "dense.h5")
    ts = run.timeseries
    assert ts.n_collisions.sum() > 100
    umax = max(np.linalg.norm(peculiar(s.pos, s.vel), axis=1).max()
               for s in run.iter_snapshots())
    bound = 2 * umax * cfg.dt_sei / (2 * cfg.r_p)
    assert 0 < ts.max_overlap.max() <= bound, (ts.max_overlap.max(), bound)


def test_dt_sei_is_validated():
    with pytest.raises(ConfigError, match="dt_sei"):
        RingConfig(integrator="sei", dt_sei=0.0)
    with pytest.raises(ConfigError, match="dt_sei"):
        RingConfig(integrator="sei", dt_sei=4.0)
