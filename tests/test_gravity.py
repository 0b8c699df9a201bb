"""Direct self-gravity and its jerk against a brute-force sum over explicitly built images.

Expected values: for each i and each j != i, every image (k, m), k, m in -2..2, of j is built
(at x_j + k lx, y_j - 1.5 k lx t + m ly, moving with vy_j - 1.5 k lx) and the one in the
box-sized region centred on i is kept (docs/design.md: "the box-sized region centred on the
particle: the exact form of the paper's nine-subregion method"); then
acc_i = G m sum r/r^3 and jerk_i = G m sum [v/r^3 - 3 (r.v) r/r^5], in numpy.
"""

import math
from fractions import Fraction

import numpy as np
import pytest
from conftest import on_one_and_two_threads

from ringbox.core.box import ShearingBox
from ringbox.core.kernels.gravity import (
    ACC32_PARTICLES_PER_RANGE,
    gravity_delta,
    gravity_direct,
    gravity_direct_acc,
    gravity_direct_acc32,
)

SHEAR = 1.5
GM = 1.5  # G = 1, m = 1.5 (docs/design.md section 1)
LX, LY = 31.0, 27.0
T = 5.3  # 1.5 LX T = 246.45 = 3.45 (mod 27): a nonzero shear offset


def exact_offset(lx, ly, t):
    """1.5 lx t reduced into [0, ly), exactly (the y shift of the image at k = -1)."""
    s = Fraction(3, 2) * Fraction(lx) * Fraction(t)
    return float(s - Fraction(ly) * math.floor(s / Fraction(ly)))


def particles(n, seed, lx=LX, ly=LY, min_sep=0.5):
    """n particles in the box, half of them within 1.5 of a face, no pair closer than
    min_sep (a plain periodic check), with velocities about the shear flow."""
    rng = np.random.default_rng(seed)
    pos = np.empty((0, 3))
    while len(pos) < n:
        p = np.array([rng.uniform(-lx / 2, lx / 2), rng.uniform(-ly / 2, ly / 2),
                      rng.normal(0.0, 0.7)])
        u = rng.random()
        if u < 1 / 6:
            p[0] = lx / 2 - rng.uniform(0, 1.5)
        elif u < 2 / 6:
            p[0] = -lx / 2 + rng.uniform(0, 1.5)
        elif u < 3 / 6:
            p[1] = rng.choice([-1, 1]) * (ly / 2 - rng.uniform(0, 1.5))
        if len(pos):
            d = pos - p
            d[:, 0] -= lx * np.round(d[:, 0] / lx)
            d[:, 1] -= ly * np.round(d[:, 1] / ly)  # coarse check: sheared images are ignored
            if np.min(np.einsum("ij,ij->i", d, d)) < min_sep**2:
                continue
        pos = np.vstack([pos, p])
    vel = rng.normal(0.0, 0.5, (n, 3))
    vel[:, 1] -= SHEAR * pos[:, 0]
    return pos, vel


def brute_force(pos, vel, lx, ly, t, gm=GM, return_k=False):
    """acc, jerk by explicit image enumeration (numpy, no ringbox code)."""
    n = len(pos)
    off = exact_offset(lx, ly, t)
    ks = np.arange(-2, 3)
    ms = np.arange(-2, 3)
    kk, mm = (a.ravel() for a in np.meshgrid(ks, ms, indexing="ij"))
    # image (k, m) of j relative to i: shape (n_i, n_j, n_images, 3)
    dr = pos[None, :, None, :] - pos[:, None, None, :]
    dr = np.broadcast_to(dr, (n, n, kk.size, 3)).copy()
    dr[..., 0] += kk * lx
    dr[..., 1] += -kk * off + mm * ly
    dv = np.broadcast_to(vel[None, :, None, :] - vel[:, None, None, :], dr.shape).copy()
    dv[..., 1] -= SHEAR * kk * lx
    inside = ((-lx / 2 <= dr[..., 0]) & (dr[..., 0] < lx / 2)
              & (-ly / 2 <= dr[..., 1]) & (dr[..., 1] < ly / 2))
    assert np.all(inside.sum(axis=2) == 1)  # exactly one image of j in i's region
    sel = np.argmax(inside, axis=2)
    r = np.take_along_axis(dr, sel[..., None, None], axis=2)[:, :, 0, :]
    v = np.take_along_axis(dv, sel[..., None, None], axis=2)[:, :, 0, :]
    r2 = np.einsum("ijk,ijk->ij", r, r)
    np.fill_diagonal(r2, np.inf)  # no self term
    rinv3 = r2**-1.5
    rv = np.einsum("ijk,ijk->ij", r, v)
    acc = gm * np.einsum("ij,ijk->ik", rinv3, r)
    jerk = gm * (np.einsum("ij,ijk->ik", rinv3, v)
                 - 3.0 * np.einsum("ij,ijk->ik", rv * rinv3 / r2, r))
    if return_k:
        return acc, jerk, kk[sel]
    return acc, jerk


def kernel(pos, vel, t, lx=LX, ly=LY):
    acc = np.full_like(pos, np.nan)
    jerk = np.full_like(pos, np.nan)
    gravity_direct(pos, vel, lx, ly, ShearingBox(lx, ly).offset(t), GM, acc, jerk)
    return acc, jerk


def rel_err(a, b):
    """Largest per-particle error |a_i - b_i| / |b_i|."""
    return float(np.max(np.linalg.norm(a - b, axis=1) / np.linalg.norm(b, axis=1)))


def test_brute_force_sees_the_shear():
    """The reference itself: pairs across the radial boundary exist, and a wrong image shift
    (offset 0) changes the answer well beyond the tolerance, so the comparison has teeth."""
    pos, vel = particles(200, seed=1)
    acc, jerk, k = brute_force(pos, vel, LX, LY, T, return_k=True)
    assert (k == 1).sum() > 500 and (k == -1).sum() > 500
    acc0, jerk0 = brute_force(pos, vel, LX, LY, 0.0)
    assert rel_err(acc0, acc) > 1e-3 and rel_err(jerk0, jerk) > 1e-3


@pytest.mark.parametrize(("t", "tol"), [(T, 1e-12), (1234.5678, 1e-10)])
def test_direct_equals_brute_force(t, tol):
    """1e-12 at t = 5.3. At t = 1234.5678 the code's offset 1.5 lx t = 57407 is formed in
    floating point (one ulp 7e-12): image positions carry that, relative to separations
    >= 0.5, hence 1e-10 there."""
    pos, vel = particles(200, seed=1)
    acc, jerk = kernel(pos, vel, t)
    acc_bf, jerk_bf = brute_force(pos, vel, LX, LY, t)
    assert rel_err(acc, acc_bf) < tol
    assert rel_err(jerk, jerk_bf) < tol


def test_two_particles_by_hand():
    """One pair straddling the radial boundary at a time with a shear offset, by hand."""
    lx, ly, t = 10.0, 12.0, 1.0  # 1.5 lx t = 15 = 3 (mod 12)
    pos = np.array([[4.8, 1.0, 0.0], [-4.7, -1.5, 0.4]])
    vel = np.array([[0.1, -7.2, 0.0], [-0.2, 7.05, 0.3]])
    # j's image at +lx: (5.3, -1.5 - 3, 0.4), velocity (-0.2, 7.05 - 15, 0.3)
    r = np.array([5.3 - 4.8, -4.5 - 1.0, 0.4])
    v = np.array([-0.2 - 0.1, 7.05 - 15.0 + 7.2, 0.3])
    d = math.sqrt(r @ r)
    a_exp = GM * r / d**3
    j_exp = GM * (v / d**3 - 3 * (r @ v) * r / d**5)
    acc, jerk = kernel(pos, vel, t, lx, ly)
    np.testing.assert_allclose(acc, [a_exp, -a_exp], rtol=1e-13, atol=0)
    np.testing.assert_allclose(jerk, [j_exp, -j_exp], rtol=1e-13, atol=0)


def straddling_clusters(n, seed, lx, ly, width=5.0, min_sep=0.5):
    """Two clusters against the radial faces, x in [lx/2 - width, lx/2) and [-lx/2, -lx/2 +
    width), y in a band |y| < ly/8 - 0.5; no pair closer than min_sep (checked directly, the
    clusters' k = +-1 pairs through the brute force below)."""
    rng = np.random.default_rng(seed)
    pos = np.empty((0, 3))
    while len(pos) < n:
        side = rng.choice([-1.0, 1.0])
        p = np.array([side * (lx / 2 - rng.uniform(0, width)),
                      rng.uniform(-ly / 8 + 0.5, ly / 8 - 0.5), rng.normal(0.0, 1.0)])
        p[0] = min(p[0], np.nextafter(lx / 2, 0))
        if len(pos):
            d = pos - p
            if np.min(np.einsum("ij,ij->i", d, d)) < min_sep**2:
                continue
        pos = np.vstack([pos, p])
    vel = rng.normal(0.0, 0.5, (n, 3))
    vel[:, 1] -= SHEAR * pos[:, 0]
    return pos, vel


def test_jerk_is_time_derivative_along_straight_lines():
    """jerk = d acc / dt along x(t) = x0 + v (t - t0), with the shear offset also at t.

    Fourth-order central difference with step 1e-3. The derivative exists only where no pair
    switches image within the stencil; the configuration is built for that: two clusters at
    the radial faces (half their pairs meet through the images at +-lx, sheared), in a band
    of y, at a time where the offset is ly/4, so every pair's image lies well inside the
    region centred on i. The brute force checks that no image switches in the stencil."""
    lx, ly = 31.0, 60.0
    t0 = (ly / 4 + 3 * ly) / (SHEAR * lx)  # offset = ly / 4
    dt = 1e-3
    pos, vel = straddling_clusters(200, seed=2, lx=lx, ly=ly)
    acc0, jerk = kernel(pos, vel, t0, lx, ly)
    k0 = brute_force(pos, vel, lx, ly, t0, return_k=True)[2]
    assert (k0 != 0).sum() > 10000  # many pairs feel each other across the sheared boundary
    samples = {}
    for s in (-2, -1, 1, 2):
        p = pos + s * dt * vel  # unwrapped: the kernel takes nearest images of any positions
        samples[s] = kernel(p, vel, t0 + s * dt, lx, ly)[0]
        ks = brute_force(p, vel, lx, ly, t0 + s * dt, return_k=True)[2]
        assert np.array_equal(ks, k0)
    fd = (8 * (samples[1] - samples[-1]) - (samples[2] - samples[-2])) / (12 * dt)
    assert rel_err(fd, jerk) < 1e-7
    # and the shear term matters: leaving the offset at t0 spoils the derivative
    stale = {s: kernel(pos + s * dt * vel, vel, t0, lx, ly)[0] for s in (-2, -1, 1, 2)}
    fd_stale = (8 * (stale[1] - stale[-1]) - (stale[2] - stale[-2])) / (12 * dt)
    assert rel_err(fd_stale, jerk) > 1e-3


def test_delta_equals_fresh_sum():
    pos, vel = particles(200, seed=3)
    t = T
    acc, jerk = kernel(pos, vel, t)
    rng = np.random.default_rng(4)
    changed = np.array([17, 3, 150, 4, 199, 0], dtype=np.int64)
    old_pos, old_vel = pos[changed].copy(), vel[changed].copy()
    pos[changed] += rng.normal(0, 0.1, (len(changed), 3))
    vel[changed] += rng.normal(0, 0.3, (len(changed), 3))
    pos[199, 0] = LX / 2 - 1e-3  # one moved to the very edge
    acc_fresh, jerk_fresh = kernel(pos, vel, t)
    assert rel_err(acc_fresh, acc) > 1e-4  # the change is visible
    gravity_delta(pos, vel, old_pos, old_vel, changed, LX, LY, ShearingBox(LX, LY).offset(t),
                  GM, acc, jerk)
    assert rel_err(acc, acc_fresh) < 1e-12
    assert rel_err(jerk, jerk_fresh) < 1e-12
    acc_bf, jerk_bf = brute_force(pos, vel, LX, LY, t)
    assert rel_err(acc, acc_bf) < 1e-12
    assert rel_err(jerk, jerk_bf) < 1e-12


def test_thread_count_does_not_change_result():
    """gravity_direct and gravity_delta, on 1 thread and on 2: bitwise equal."""
    pos, vel = particles(200, seed=5)
    changed = np.array([5, 77, 123], dtype=np.int64)
    old_pos, old_vel = pos[changed].copy(), vel[changed].copy()
    new_pos, new_vel = pos.copy(), vel.copy()
    new_pos[changed] += 0.05
    new_vel[changed] -= 0.1
    offset = ShearingBox(LX, LY).offset(T)

    def run():
        acc, jerk = kernel(pos, vel, T)
        a2, j2 = acc.copy(), jerk.copy()
        gravity_delta(new_pos, new_vel, old_pos, old_vel, changed, LX, LY, offset, GM, a2, j2)
        return acc, jerk, a2, j2

    out = on_one_and_two_threads(run)
    for x, y in zip(out[0], out[1], strict=True):
        assert np.array_equal(x, y)


def acceleration_on_1_and_2_threads(kernel, pos, lx, ly, offset):
    """[acc on 1 thread, acc on 2] of an acceleration-only kernel."""

    def run():
        acc = np.full_like(pos, np.nan)
        kernel(pos, lx, ly, offset, GM, acc)
        return acc

    return on_one_and_two_threads(run)


@pytest.mark.parametrize(("t", "tol"), [(T, 1e-12), (1234.5678, 1e-10)])
def test_acceleration_only_equals_brute_force(t, tol):
    """gravity_direct_acc (the SEI kick's kernel): the brute-force acceleration, as for
    gravity_direct (same tolerances and reasons), and the same result on 1 and 2 threads."""
    pos, vel = particles(200, seed=1)
    acc_bf, _ = brute_force(pos, vel, LX, LY, t)
    offset = ShearingBox(LX, LY).offset(t)

    out = acceleration_on_1_and_2_threads(gravity_direct_acc, pos, LX, LY, offset)
    assert rel_err(out[0], acc_bf) < tol
    assert np.array_equal(out[0], out[1])


@pytest.mark.parametrize("t", [T, 1234.5678])
def test_float32_acceleration_within_its_stated_error(t):
    """gravity_direct_acc32 (gravity_precision = "float32"): the brute-force acceleration to
    float32 accuracy. Positions carry 2^-24 ~ 6e-8 of the box; the per-particle error measured
    in validation/accuracy.py is median ~1e-6, 99th percentile ~1e-5 of |a|. Here the bound is
    on the worst particle (3e-4), and the median must be float32-sized (below 1e-5) yet not
    float64-sized (above 1e-9: the arithmetic really is single precision). Bit-identical on 1
    and 2 threads."""
    pos, vel = particles(200, seed=3)
    acc_bf, _ = brute_force(pos, vel, LX, LY, t)
    offset = ShearingBox(LX, LY).offset(t)

    out = acceleration_on_1_and_2_threads(gravity_direct_acc32, pos, LX, LY, offset)
    err = np.linalg.norm(out[0] - acc_bf, axis=1) / np.linalg.norm(acc_bf, axis=1)
    assert err.max() < 3e-4
    assert 1e-9 < np.median(err) < 1e-5
    assert np.array_equal(out[0], out[1])


def test_float32_pairs_taken_once_over_several_ranges():
    """With N above ACC32_PARTICLES_PER_RANGE the float32 kernel splits the rows into ranges
    with their own buffers (each pair once, added to i, subtracted from j): every pair must
    still be counted, once, at its nearest image. Against the float64 kernel (itself equal to
    the brute-force sum above): float32-sized errors, and no bit changed by the thread count."""
    n = 4 * ACC32_PARTICLES_PER_RANGE + 77
    lx, ly = 62.0, 55.0
    pos, _ = particles(n, seed=5, lx=lx, ly=ly, min_sep=0.8)
    offset = ShearingBox(lx, ly).offset(T)
    ref = np.empty_like(pos)
    gravity_direct_acc(pos, lx, ly, offset, GM, ref)

    out = acceleration_on_1_and_2_threads(gravity_direct_acc32, pos, lx, ly, offset)
    err = np.linalg.norm(out[0] - ref, axis=1) / np.linalg.norm(ref, axis=1)
    assert err.max() < 1e-3 and np.median(err) < 1e-5
    assert np.array_equal(out[0], out[1])
