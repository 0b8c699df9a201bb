"""Shearing-periodic boundaries: wrapping and nearest images against explicit enumeration.

Conventions (docs/design.md section 2): the image of the box at radial offset k lx sits at
y - 1.5 k lx t (mod ly) and moves with vy - 1.5 k lx. Expected values are built here from that
rule alone, with the y shift 1.5 k lx t reduced mod ly in exact rational arithmetic (Fraction), so
they do not share the code's floating-point reduction.
"""

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from ringbox.core.box import ShearingBox

SHEAR = 1.5
KS = range(-2, 3)  # radial image indices enumerated
MS = range(-2, 3)  # azimuthal image indices enumerated


def exact_shift(lx, ly, t, k):
    """The y shift -1.5 k lx t of image k, reduced into [0, ly), exactly, as a float."""
    s = -Fraction(3, 2) * k * Fraction(lx) * Fraction(t)
    return float(s - Fraction(ly) * math.floor(s / Fraction(ly)))


def shift_tolerance(lx, t):
    """The code forms 1.5 lx t in floating point: its rounding is inherited by every y."""
    return 1e-12 + 8 * np.finfo(float).eps * SHEAR * lx * abs(t)


def expected_wrap(x, y, vy, lx, ly, t):
    """Map one particle into the box by the rule of docs/design.md, with exact arithmetic.

    k = floor((x + lx/2) / lx) boxes out; x -> x - k lx, y -> y + 1.5 k lx t, vy -> vy + 1.5 k lx,
    then y reduced into [-ly/2, ly/2).
    """
    fx, fy, flx, fly, ft = (Fraction(v) for v in (x, y, lx, ly, t))
    k = math.floor((fx + flx / 2) / flx)
    if float(fx - k * flx) >= lx / 2:  # a point within rounding of +lx/2 belongs to the next box
        k += 1
    xn = fx - k * flx
    yn = fy + Fraction(3, 2) * k * flx * ft
    yn -= fly * math.floor((yn + fly / 2) / fly)
    return float(xn), float(yn), vy + SHEAR * k * lx, k


def periodic_diff(a, b, period):
    d = np.asarray(a) - np.asarray(b)
    return d - period * np.round(d / period)


# --- wrap ---------------------------------------------------------------------------------------

@settings(max_examples=200, deadline=None)
# found by hypothesis: x = 1.5 lx (rounded down) was put one ulp below -lx/2 (k = 2, not 1)
@example(lx=3.666605908441464, ly=1.0, t=0.0, fx=[1.5], fy=0.0, seed=0)
@given(
    lx=st.floats(1.0, 100.0), ly=st.floats(1.0, 100.0), t=st.floats(0.0, 1e4),
    fx=st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=8),
    fy=st.floats(-4.0, 4.0), seed=st.integers(0, 2**32 - 1),
)
def test_wrap_property(lx, ly, t, fx, fy, seed):
    rng = np.random.default_rng(seed)
    n = len(fx)
    pos = np.empty((n, 3))
    pos[:, 0] = np.array(fx) * lx
    pos[:, 1] = fy * ly + rng.uniform(-ly, ly, n)
    pos[:, 2] = rng.normal(0.0, 3.0, n)
    vel = rng.normal(0.0, 2.0, (n, 3))
    vel[:, 1] -= SHEAR * pos[:, 0]
    p0, v0 = pos.copy(), vel.copy()
    n_cross = ShearingBox(lx, ly).wrap(pos, vel, t)

    # in the half-open box, z and vx, vz untouched
    assert np.all((-lx / 2 <= pos[:, 0]) & (pos[:, 0] < lx / 2))
    assert np.all((-ly / 2 <= pos[:, 1]) & (pos[:, 1] < ly / 2))
    assert np.array_equal(pos[:, 2], p0[:, 2])
    assert np.array_equal(vel[:, [0, 2]], v0[:, [0, 2]])
    # peculiar velocity (vx, vy + 1.5 x, vz) unchanged
    u0 = v0[:, 1] + SHEAR * p0[:, 0]
    u1 = vel[:, 1] + SHEAR * pos[:, 0]
    assert np.allclose(u1, u0, rtol=0, atol=1e-12 * (1 + SHEAR * lx * 4))
    # the new state is the image given by the rule, with exact arithmetic
    ks, n_ambiguous = [], 0
    for i in range(n):
        xe, ye, vye, k = expected_wrap(p0[i, 0], p0[i, 1], v0[i, 1], lx, ly, t)
        if abs(abs(xe) - lx / 2) < 1e-12 * lx * 4:
            # within rounding of a face, the code's floor may pick the neighbouring image: the
            # in-box check above still holds it to the half-open interval
            n_ambiguous += 1
            if abs(pos[i, 0] - xe) > lx / 2:
                dk = 1 if xe > 0 else -1
                xe, ye = xe - dk * lx, ye + dk * SHEAR * lx * t
                vye, k = vye + dk * SHEAR * lx, k + dk
        ks.append(k)
        assert pos[i, 0] == pytest.approx(xe, abs=1e-12 * lx * 4)
        tol_y = shift_tolerance(lx, t) * (abs(k) + 1) + 1e-12 * ly * 8
        assert abs(periodic_diff(pos[i, 1], ye, ly)) <= tol_y
        assert vel[i, 1] == pytest.approx(vye, abs=1e-12 * (abs(v0[i, 1]) + lx * 8))
    # crossings counted: every particle that changed radial box
    assert abs(n_cross - sum(k != 0 for k in ks)) <= n_ambiguous


def test_wrap_edges_half_open():
    """Points exactly on, or one ulp outside, the faces land in [-l/2, l/2)."""
    lx, ly, t = 20.0, 30.0, 7.3
    box = ShearingBox(lx, ly)
    xs = [lx / 2, -lx / 2, np.nextafter(-lx / 2, -np.inf), np.nextafter(lx / 2, -np.inf),
          np.nextafter(lx / 2, np.inf), 1.5 * lx, -1.5 * lx]
    ys = [ly / 2, -ly / 2, np.nextafter(-ly / 2, -np.inf), np.nextafter(ly / 2, -np.inf),
          np.nextafter(ly / 2, np.inf), 2.5 * ly, -2.5 * ly]
    pts = [(x, y) for x in xs for y in ys]
    pos = np.array([[x, y, 0.0] for x, y in pts])
    vel = np.zeros_like(pos)
    vel[:, 1] = -SHEAR * pos[:, 0]
    u0 = vel[:, 1] + SHEAR * pos[:, 0]
    box.wrap(pos, vel, t)
    assert np.all((-lx / 2 <= pos[:, 0]) & (pos[:, 0] < lx / 2))
    assert np.all((-ly / 2 <= pos[:, 1]) & (pos[:, 1] < ly / 2))
    assert np.allclose(vel[:, 1] + SHEAR * pos[:, 0], u0, atol=1e-12)
    # a point already inside stays exactly where it is and is not counted as a crossing
    inside = np.array([[np.nextafter(lx / 2, -np.inf), 0.0, 0.0],
                       [0.0, np.nextafter(ly / 2, -np.inf), 0.0], [-lx / 2, -ly / 2, 0.0]])
    vin = np.zeros_like(inside)
    p_in, v_in = inside.copy(), vin.copy()
    assert box.wrap(inside, vin, t) == 0
    assert np.array_equal(inside, p_in) and np.array_equal(vin, v_in)
    # x = +lx/2 exactly belongs to the next box: it becomes -lx/2 with y + 1.5 lx t
    pos1 = np.array([[lx / 2, 0.0, 0.0]])
    vel1 = np.array([[0.0, -SHEAR * lx / 2, 0.0]])
    assert box.wrap(pos1, vel1, t) == 1
    assert pos1[0, 0] == -lx / 2
    assert abs(periodic_diff(pos1[0, 1], exact_shift(lx, ly, t, -1), ly)) < 1e-12
    assert vel1[0, 1] == pytest.approx(SHEAR * lx / 2)


def test_wrap_direction_of_shift():
    """Leaving through +lx/2 re-enters at x - lx with y + 1.5 lx t and vy + 1.5 lx (and the
    reverse through -lx/2), for a hand-picked case with small numbers."""
    lx, ly, t = 10.0, 40.0, 2.0  # 1.5 lx t = 30 = -10 (mod 40)
    box = ShearingBox(lx, ly)
    pos = np.array([[5.5, 1.0, 0.3], [-5.5, 1.0, -0.3]])
    vel = np.array([[0.1, -8.25, 0.0], [0.1, 8.25, 0.0]])
    assert box.wrap(pos, vel, t) == 2
    np.testing.assert_allclose(pos, [[-4.5, -9.0, 0.3], [4.5, 11.0, -0.3]], atol=1e-13)
    np.testing.assert_allclose(vel, [[0.1, 6.75, 0.0], [0.1, -6.75, 0.0]], atol=1e-13)


# --- displacement -------------------------------------------------------------------------------

def enumerated_images(ri, rj, vi, vj, lx, ly, t):
    """All images (k, m) of j relative to i, with k, m in -2..2.

    Image (k, m) of j sits at (x_j + k lx, y_j - 1.5 k lx t + m ly, z_j) and moves with
    vy_j - 1.5 k lx; the shift -1.5 k lx t is taken reduced mod ly (any representative names
    the same image set, and m runs over enough integers to cover the box).
    """
    out = []
    for k in KS:
        s = exact_shift(lx, ly, t, k)
        for m in MS:
            dr = np.array([rj[0] + k * lx - ri[0], rj[1] + s + m * ly - ri[1], rj[2] - ri[2]])
            dv = np.array([vj[0] - vi[0], vj[1] - SHEAR * k * lx - vi[1], vj[2] - vi[2]])
            out.append((k, m, dr, dv))
    return out


def check_displacement(box, ri, rj, vi, vj, t):
    lx, ly = box.lx, box.ly
    dr, dv, k = box.displacement(ri, rj, vi, vj, t)
    images = enumerated_images(ri, rj, vi, vj, lx, ly, t)
    tol = shift_tolerance(lx, t) * 3 + 1e-12 * (lx + ly)
    # the box-sized region centred on i holds one image of j (two or more only on a tie, at
    # exactly half a box, within rounding): j's image is that one
    inside = [im for im in images
              if abs(im[2][0]) <= lx / 2 + tol and abs(im[2][1]) <= ly / 2 + tol]
    assert 1 <= len(inside) <= 4
    match = [im for im in inside if im[0] == k and np.all(np.abs(im[2] - dr) <= tol)]
    assert len(match) == 1, (dr, k, inside)
    np.testing.assert_allclose(dv, match[0][3], rtol=0, atol=1e-12 * (1 + lx))
    if len(inside) == 1:
        assert -lx / 2 <= dr[0] <= lx / 2 and -ly / 2 <= dr[1] <= ly / 2
    # and it is the nearest image whenever some image is closer than half the shorter side
    dists = [np.linalg.norm(im[2]) for im in images]
    best = int(np.argmin(dists))
    if dists[best] < 0.5 * min(lx, ly) - 1e-9:
        assert images[best][0] == k
        np.testing.assert_allclose(dr, images[best][2], rtol=0, atol=tol)
    return dr, dv, k


@settings(max_examples=300, deadline=None)
@given(
    lx=st.floats(2.0, 80.0), ly=st.floats(2.0, 80.0),
    t=st.one_of(st.floats(0.0, 10.0), st.floats(0.0, 1e4), st.just(1e4)),
    a=st.tuples(*[st.floats(-0.5, 0.4999999)] * 2), b=st.tuples(*[st.floats(-0.5, 0.4999999)] * 2),
    z=st.tuples(st.floats(-3, 3), st.floats(-3, 3)),
    v=st.lists(st.floats(-3, 3), min_size=6, max_size=6),
)
def test_displacement_is_the_enumerated_image(lx, ly, t, a, b, z, v):
    box = ShearingBox(lx, ly)
    ri = np.array([a[0] * lx, a[1] * ly, z[0]])
    rj = np.array([b[0] * lx, b[1] * ly, z[1]])
    vi = np.array(v[:3]) + [0.0, -SHEAR * ri[0], 0.0]
    vj = np.array(v[3:]) + [0.0, -SHEAR * rj[0], 0.0]
    check_displacement(box, ri, rj, vi, vj, t)


def test_displacement_arrays_at_large_time():
    """Many pairs at once (the array interface), many near the radial faces, t up to 1e4."""
    rng = np.random.default_rng(11)
    lx, ly = 17.0, 23.0
    box = ShearingBox(lx, ly)
    n = 400
    ri = np.column_stack([rng.uniform(-lx / 2, lx / 2, n), rng.uniform(-ly / 2, ly / 2, n),
                          rng.normal(0, 1, n)])
    rj = np.column_stack([rng.uniform(-lx / 2, lx / 2, n), rng.uniform(-ly / 2, ly / 2, n),
                          rng.normal(0, 1, n)])
    edge = rng.random(n) < 0.5  # half the pairs straddle the radial boundary
    ri[edge, 0] = lx / 2 - rng.uniform(0, 1, edge.sum())
    rj[edge, 0] = -lx / 2 + rng.uniform(0, 1, edge.sum())
    vi = rng.normal(0, 1, (n, 3))
    vj = rng.normal(0, 1, (n, 3))
    vi[:, 1] -= SHEAR * ri[:, 0]
    vj[:, 1] -= SHEAR * rj[:, 0]
    for t in (0.0, 3.21, 987.6, 1e4):
        dr, dv, k = box.displacement(ri, rj, vi, vj, t)
        assert dr.shape == (n, 3) and dv.shape == (n, 3) and k.shape == (n,)
        for p in range(n):
            _, _, kp = check_displacement(box, ri[p], rj[p], vi[p], vj[p], t)
            assert kp == k[p]
        assert np.all(k[edge] == 1)  # j's nearest image is the one at +lx (to the right of i)
        # the image's relative velocity carries -1.5 k lx: peculiar velocities differ by the
        # relative peculiar velocity plus the shear across the (small) separation
        uij = (vj[:, 1] + SHEAR * rj[:, 0]) - (vi[:, 1] + SHEAR * ri[:, 0])
        np.testing.assert_allclose(dv[:, 1], uij - SHEAR * dr[:, 0], atol=1e-11)


def test_displacement_corner_is_region_not_euclidean():
    """docs/design.md section 2: j's image is the one in the box-sized region centred on i.
    Near a corner, with a shear offset, that can differ from the Euclidean nearest of all
    images; pin the convention down (gravity's nine-subregion method depends on it)."""
    lx = ly = 10.0
    t = 1.0 / 3.0  # 1.5 lx t = 5 = ly / 2
    box = ShearingBox(lx, ly)
    ri = np.array([-4.9, -4.9, 0.0])
    rj = np.array([-0.1, 0.05, 0.0])  # k = 0 image at (4.8, 4.95)
    dr, _, k = box.displacement(ri, rj, np.zeros(3), np.zeros(3), t)
    assert k == 0
    np.testing.assert_allclose(dr, [4.8, 4.95, 0.0], atol=1e-12)
    # the image at k = -1 sits at (-5.2, 4.95 + 5 - 10) = (-5.2, -0.05): closer, but outside
    assert math.hypot(-5.2, -0.05) < math.hypot(4.8, 4.95)


def test_image_is_the_shifted_copy_that_displacement_picks():
    """ShearingBox.image(pos, k, t) is the image displacement uses: for every pair, r_i plus
    the nearest-image separation is j's image at the k displacement returns, y mod ly."""
    rng = np.random.default_rng(8)
    box = ShearingBox(17.0, 23.0)
    t = 4.3
    ri = np.column_stack([rng.uniform(-8.5, 8.5, 200), rng.uniform(-11.5, 11.5, 200),
                          rng.normal(size=200)])
    rj = np.column_stack([rng.uniform(-8.5, 8.5, 200), rng.uniform(-11.5, 11.5, 200),
                          rng.normal(size=200)])
    dr, _, k = box.displacement(ri, rj, ri, rj, t)
    assert set(k) == {-1, 0, 1}
    img = box.image(rj, k, t)
    got = img - ri
    got[:, 1] -= box.ly * np.rint((got[:, 1] - dr[:, 1]) / box.ly)
    np.testing.assert_allclose(got, dr, atol=1e-12)
    assert not np.shares_memory(img, rj) and np.array_equal(img[:, 2], rj[:, 2])
