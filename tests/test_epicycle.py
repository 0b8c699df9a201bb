"""Free epicycles: the Hermite integrator through ``Simulation`` against Hill's equations solved
by hand, across the shearing-periodic boundaries.

Without gravity, Hill's equations (Eq. 2, Omega = 1) are ax = 2 vy + 3 x, ay = -2 vx, az = -z.
ay = -2 vx integrates to vy + 2 x = const =: b/2; then ax = 2 (b/2 - 2 x) + 3 x = b - x, so
x = b + e cos(t - phi): an epicycle of amplitude e about the guiding centre b, and
    x  = b + e cos(t - phi),          vx = -e sin(t - phi),
    y  = yc - 1.5 b t - 2 e sin(t - phi),   vy = -1.5 b - 2 e cos(t - phi),
    z  = i cos(t - psi),              vz = -i sin(t - psi).
Hence b = 4 x + 2 vy, and since 3 x + 2 vy = -e cos(t - phi),
e = sqrt(vx^2 + (3 x + 2 vy)^2), and yc = y - 2 vx + 1.5 b t (the azimuthal guiding centre at
t = 0). (Eq. 11 of the paper is the same with phi shifted by pi.)

Across the radial boundary, the particle at x is the image of one at x -+ lx: crossing
x = +lx/2 sends x -> x - lx, vy -> vy + 1.5 lx, y -> y + 1.5 lx t. Then
    e is unchanged (vx and 3 x + 2 vy are),
    b -> b - lx (4 (x - lx) + 2 (vy + 1.5 lx) = b - lx): b - x, not b, is what is kept,
    yc -> y + 1.5 lx t - 2 vx + 1.5 (b - lx) t = yc (mod ly): unchanged,
and the peculiar velocity (vx, vy + 1.5 x, vz) is unchanged. So in the box, b + k lx and e and
yc (mod ly) are constants, with k the net number of outward crossings through +lx/2 (minus
those through -lx/2).
"""

import math

import numpy as np
import pytest

from ringbox.core.config import RingConfig
from ringbox.core.simulation import Simulation

SHEAR = 1.5
LX = LY = 20.0

# guiding centres near the radial faces, amplitudes up to 3: several cross every orbit
B = np.array([9.0, -8.5, 9.9, 0.5, -9.7, 7.5, 10.0])
E = np.array([2.0, 3.0, 0.5, 0.0, 1.2, 3.0, 0.25])
PHI = np.array([0.3, 1.7, 4.0, 0.0, 2.5, 5.5, 1.0])
YC = np.array([1.0, -5.0, 8.0, 3.0, -9.0, 0.0, 9.9])
INC = np.array([0.5, 0.0, 1.0, 0.2, 0.3, 0.7, 0.05])
PSI = np.array([0.1, 0.0, 2.0, 1.0, 3.0, 4.0, 0.5])


def analytic(t, theta=None):
    """Unwrapped state (pos, vel, acc) at time t; theta is the epicyclic phase (default t)."""
    th = t if theta is None else theta
    c, s = np.cos(th - PHI), np.sin(th - PHI)
    cz, sz = np.cos(th - PSI), np.sin(th - PSI)
    pos = np.column_stack([B + E * c, YC - SHEAR * B * t - 2 * E * s, INC * cz])
    vel = np.column_stack([-E * s, -SHEAR * B - 2 * E * c, -INC * sz])
    acc = np.column_stack([-E * c, 2 * E * s, -INC * cz])
    return pos, vel, acc


def to_box(pos, vel, t):
    """Map unwrapped states into the box by the rule of docs/design.md (as ShearingBox.wrap)."""
    pos, vel = pos.copy(), vel.copy()
    k = np.floor((pos[:, 0] + LX / 2) / LX)
    pos[:, 0] -= k * LX
    pos[:, 1] += k * SHEAR * LX * t
    vel[:, 1] += k * SHEAR * LX
    pos[:, 1] = (pos[:, 1] + LY / 2) % LY - LY / 2
    return pos, vel, k


def box_error(p, q):
    d = p - q
    d[:, 1] -= LY * np.round(d[:, 1] / LY)
    return np.abs(d).max()


def make_sim(integrator="hermite"):
    p0, v0, _ = analytic(0.0)
    p0, v0, _ = to_box(p0, v0, 0.0)
    cfg = RingConfig(n=len(B), lx=LX, ly=LY, gravity="none", collisions=False,
                     integrator=integrator)
    return Simulation(cfg, pos=p0, vel=v0)


def invariants(pos, vel, t):
    b = 4 * pos[:, 0] + 2 * vel[:, 1]
    e = np.hypot(vel[:, 0], 3 * pos[:, 0] + 2 * vel[:, 1])
    yc = pos[:, 1] - 2 * vel[:, 0] + SHEAR * b * t
    return b, e, yc


def test_analytic_solution_solves_hill_equations():
    """The hand solution above: velocity = d pos/dt (finite difference), acceleration =
    d vel/dt, and the acceleration is Hill's, with the invariants as stated."""
    for t in (0.0, 1.234, 17.0, 60.0):
        pos, vel, acc = analytic(t)
        dt = 1e-5
        fd_v = (analytic(t + dt)[0] - analytic(t - dt)[0]) / (2 * dt)
        fd_a = (analytic(t + dt)[1] - analytic(t - dt)[1]) / (2 * dt)
        np.testing.assert_allclose(fd_v, vel, atol=1e-7)
        np.testing.assert_allclose(fd_a, acc, atol=1e-7)
        hill = np.column_stack([2 * vel[:, 1] + 3 * pos[:, 0], -2 * vel[:, 0], -pos[:, 2]])
        np.testing.assert_allclose(acc, hill, atol=1e-13)
        b, e, yc = invariants(pos, vel, t)
        np.testing.assert_allclose(b, B, atol=1e-13)
        np.testing.assert_allclose(e, E, atol=1e-13)
        np.testing.assert_allclose(yc, YC, atol=1e-12)
        # and through the boundary map: e, yc (mod ly) and the peculiar velocity kept,
        # b shifted by -k lx
        pb, vb, k = to_box(pos, vel, t)
        b2, e2, yc2 = invariants(pb, vb, t)
        np.testing.assert_allclose(b2 + k * LX, B, atol=1e-12)
        np.testing.assert_allclose(e2, E, atol=1e-12)
        d = yc2 - YC
        np.testing.assert_allclose(d - LY * np.round(d / LY), 0, atol=1e-10)
        np.testing.assert_allclose(vb[:, 1] + SHEAR * pb[:, 0], vel[:, 1] + SHEAR * pos[:, 0],
                                   atol=1e-12)


@pytest.mark.parametrize("integrator", ["hermite", "sei"])
def test_free_epicycles_over_ten_orbits(integrator):
    """10 orbits (t = 20 pi) with h = 2 pi / 1000: positions within 1e-8 r_h of the analytic
    solution mapped into the box, velocities within 1e-8 r_h Omega; b + k lx, e, yc constant
    to 1e-10 (yc to 1e-9, see below) at every step, across dozens of radial crossings.

    The free step is the (2,2) Pade approximant of the propagator: its phase lags by h^5/720
    per step, so after 10 orbits the positions are off by about 2 e T h^4 / 720 ~ 8e-10.
    SEI's drift is exact (tests/test_sei.py); only round-off remains.
    """
    per_orbit = 1000
    h = 2 * math.pi / per_orbit
    sim = make_sim(integrator)
    b0, e0, yc0 = invariants(sim.pos, sim.vel, 0.0)
    k0 = to_box(*analytic(0.0)[:2], 0.0)[2]  # image index of the start (particle 6: +1)
    assert k0[6] == 1
    np.testing.assert_allclose(b0 + k0 * LX, B, atol=1e-12)
    k_net = k0.copy()  # plus outward crossings through +lx/2, minus those through -lx/2
    crossings = np.zeros(len(B), dtype=int)
    k_prev = k0.copy()
    analytic_crossings = np.zeros(len(B), dtype=int)
    worst = dict(pos=0.0, vel=0.0, b=0.0, e=0.0, yc=0.0)
    x_prev = sim.pos[:, 0].copy()
    y_prev = sim.pos[:, 1].copy()
    y_wraps = 0
    for step in range(1, 10 * per_orbit + 1):
        sim.step(h)
        x = sim.pos[:, 0]
        jump = np.rint((x_prev - x) / LX)  # +1: left through +lx/2, re-entered at -lx/2
        k_net += jump
        crossings += jump != 0
        x_prev = x.copy()
        y_wraps += int(np.sum((jump == 0) & (np.abs(sim.pos[:, 1] - y_prev) > LY / 2)))
        y_prev = sim.pos[:, 1].copy()
        t = sim.t
        b, e, yc = invariants(sim.pos, sim.vel, t)
        worst["b"] = max(worst["b"], np.abs(b + k_net * LX - B).max())
        worst["e"] = max(worst["e"], np.abs(e - e0).max())
        d = yc - yc0
        worst["yc"] = max(worst["yc"], np.abs(d - LY * np.round(d / LY)).max())
        if step % 50 == 0:
            pa, va, k = to_box(*analytic(t)[:2], t)
            worst["pos"] = max(worst["pos"], box_error(sim.pos, pa))
            worst["vel"] = max(worst["vel"], np.abs(sim.vel - va).max())
            assert np.array_equal(k, k_net)  # the same image of the analytic orbit
        k_an = to_box(*analytic(t)[:2], t)[2]
        analytic_crossings += k_an != k_prev
        k_prev = k_an
    assert sim.t == pytest.approx(20 * math.pi, abs=1e-9)
    # crossings happened, as many as the analytic orbit makes
    assert np.array_equal(crossings, analytic_crossings)
    assert crossings.sum() >= 60 and (crossings >= 10).sum() >= 4
    assert crossings[3] == 0  # the circular orbit in the middle never crosses
    # the azimuthal faces too: the drift 1.5 b (up to ~15 r_h Omega) crosses ly many times
    assert y_wraps > 150
    assert worst["pos"] < 1e-8, worst
    assert worst["vel"] < 1e-8, worst
    assert worst["b"] < 1e-10, worst
    assert worst["e"] < 1e-10, worst
    # yc carries 1.5 b t with t accumulated by 10^4 additions of h (sim.t - 10^4 h ~ 1e-11)
    assert worst["yc"] < 1e-9, worst



@pytest.mark.parametrize("integrator", ["hermite", "sei"])
def test_run_loop_snapshots_and_dispersions(tmp_path, integrator):
    """The real loop (``Simulation.run``: Eq. 10 steps, or SEI's fixed one, landing on cadence
    times, the run file): every snapshot matches the analytic orbit mapped into the box, and
    the sampled rms peculiar velocities match theirs, u = (-e sin, -e cos / 2, -i sin)
    (vy + 1.5 x = -1.5 b - 2 e cos + 1.5 (b + e cos)), to 1e-8."""
    from ringbox.core.runfile import open_run

    sim = make_sim(integrator)
    sim.run(orbits=2.0, output=tmp_path / "epicycle.h5", snapshot_every=0.5, sample_every=0.1,
            checkpoint_every=1.0)
    run = open_run(tmp_path / "epicycle.h5")
    assert run.n_snapshots == 5
    np.testing.assert_allclose(run.snapshot_times, np.arange(5) * math.pi, atol=1e-12)
    for snap in run.iter_snapshots():
        pa, va, _ = to_box(*analytic(snap.t)[:2], snap.t)
        assert box_error(snap.pos, pa) < 1e-8
        assert np.abs(snap.vel - va).max() < 1e-8
    ts = run.timeseries
    assert len(ts.t) == 21
    th = ts.t[:, None]
    rms = {
        "vx_rms": np.sqrt(np.mean((E * np.sin(th - PHI)) ** 2, axis=1)),
        "vy_rms": np.sqrt(np.mean((0.5 * E * np.cos(th - PHI)) ** 2, axis=1)),
        "vz_rms": np.sqrt(np.mean((INC * np.sin(th - PSI)) ** 2, axis=1)),
    }
    for name, expected in rms.items():
        np.testing.assert_allclose(ts[name], expected, rtol=0, atol=1e-8)
