"""Hard-sphere collisions (Eqs. 7-9) and the neighbour search, against hand-built values.

Expected post-collision states are computed here from the rule alone: with n the unit vector
from i to j and v = v_j - v_i, the normal part (v.n) n becomes -epsilon (v.n) n, the tangential
part is kept, the centre-of-mass velocity is kept (equal masses), and both spheres move apart
along n by half the overlap, so the centre of mass stays and the distance becomes one diameter.
"""

import math

import numpy as np
import pytest
from conftest import on_one_and_two_threads
from hypothesis import given, settings
from hypothesis import strategies as st

from ringbox.core.box import ShearingBox
from ringbox.core.collision_laws import ConstantRestitution
from ringbox.core.kernels.collisions import PAIRS_PER_PARTICLE, find_pairs, resolve_collisions

SHEAR = 1.5
D = 0.6  # a diameter (rh_ratio ~ 0.83)
LX, LY = 20.0, 24.0


def expected_collision(ri, rj, vi, vj, epsilon, d=D):
    """Post-collision positions and velocities of an approaching, overlapping pair (numpy)."""
    r = rj - ri
    dist = np.linalg.norm(r)
    n = r / dist
    v = vj - vi
    vn = v @ n
    assert dist < d and vn < 0
    v_new = v - (1 + epsilon) * vn * n  # normal part -> -epsilon times, tangential kept
    vcm = 0.5 * (vi + vj)
    rcm = 0.5 * (ri + rj)
    return rcm - 0.5 * d * n, rcm + 0.5 * d * n, vcm - 0.5 * v_new, vcm + 0.5 * v_new


def collide(pos, vel, epsilon, offset=0.0, lx=LX, ly=LY, sweeps=1):
    pos = np.array(pos, dtype=float)
    vel = np.array(vel, dtype=float)
    out = resolve_collisions(pos, vel, lx, ly, offset, D,
                             ConstantRestitution(epsilon).kernel_args(), sweeps)
    return pos, vel, out


def pair_state(impact, overlap=0.02, speed=0.37, vz=0.05):
    """i at the origin, j approaching it along -x with impact parameter ``impact`` (in
    diameters, in y), and the centres overlapping by ``overlap`` diameters."""
    dist = (1.0 - overlap) * D
    b = impact * D
    r = np.array([math.sqrt(dist**2 - b**2), b, 0.0])
    vi = np.array([0.11, -0.07, 0.02])
    vj = vi + np.array([-speed, 0.0, vz])
    return r, vi, vj


@pytest.mark.parametrize("epsilon", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("impact", [0.0, 0.6])
def test_pair_collision_in_mid_box(impact, epsilon):
    r, vi, vj = pair_state(impact)
    ri = np.array([1.3, -2.1, 0.2])
    rj = ri + r
    pos, vel, (n_coll, max_overlap, changed, old_pos, old_vel) = collide(
        [ri, rj], [vi, vj], epsilon)
    ei, ej, ui, uj = expected_collision(ri, rj, vi, vj, epsilon)
    assert n_coll == 1
    assert max_overlap == pytest.approx(0.02, abs=1e-12)
    np.testing.assert_allclose(vel, [ui, uj], rtol=0, atol=1e-14)
    np.testing.assert_allclose(pos, [ei, ej], rtol=0, atol=1e-14)
    # conservation and geometry, directly
    np.testing.assert_allclose(vel.sum(0), vi + vj, rtol=0, atol=1e-14)
    np.testing.assert_allclose(pos.mean(0), 0.5 * (ri + rj), rtol=0, atol=1e-14)
    assert np.linalg.norm(pos[1] - pos[0]) == pytest.approx(D, abs=1e-12)
    n = r / np.linalg.norm(r)
    v0, v1 = vj - vi, vel[1] - vel[0]
    assert v1 @ n == pytest.approx(-epsilon * (v0 @ n), abs=1e-14)
    np.testing.assert_allclose(v1 - (v1 @ n) * n, v0 - (v0 @ n) * n, atol=1e-14)
    if epsilon == 1.0:  # elastic: kinetic energy kept
        assert (vel**2).sum() == pytest.approx((vi**2).sum() + (vj**2).sum(), rel=1e-14)
    # bookkeeping for gravity_delta: who changed, and their states before
    assert sorted(changed.tolist()) == [0, 1]
    order = changed.tolist()
    np.testing.assert_array_equal(old_pos, np.array([ri, rj])[order])
    np.testing.assert_array_equal(old_vel, np.array([vi, vj])[order])


def test_head_on_by_hand():
    """Numbers worked by hand: i at x = -0.29, j at +0.29 (diameter 0.6), closing at 0.5 along
    x, epsilon = 0.5: relative velocity (-0.5, 0, 0) -> (+0.25, 0, 0) about the mean (0.05,
    0.1, 0); positions pushed to -+0.3."""
    pos, vel, (n_coll, max_overlap, *_) = collide(
        [[-0.29, 0.0, 0.0], [0.29, 0.0, 0.0]], [[0.3, 0.1, 0.0], [-0.2, 0.1, 0.0]], 0.5)
    assert n_coll == 1
    assert max_overlap == pytest.approx(1 - 0.58 / 0.6, abs=1e-14)
    np.testing.assert_allclose(vel, [[-0.075, 0.1, 0.0], [0.175, 0.1, 0.0]], atol=1e-15)
    np.testing.assert_allclose(pos, [[-0.3, 0.0, 0.0], [0.3, 0.0, 0.0]], atol=1e-15)


@pytest.mark.parametrize("impact", [0.0, 0.6])
def test_receding_overlap_untouched(impact):
    r, vi, vj = pair_state(impact)
    vj = vi - (vj - vi)  # the same pair, now separating
    ri = np.array([0.0, 0.0, 0.0])
    pos0 = np.array([ri, ri + r])
    vel0 = np.array([vi, vj])
    pos, vel, (n_coll, max_overlap, changed, *_) = collide(pos0, vel0, 0.5)
    assert n_coll == 0 and len(changed) == 0
    assert np.array_equal(pos, pos0) and np.array_equal(vel, vel0)
    assert max_overlap == pytest.approx(0.02, abs=1e-12)  # counted, approaching or not


def test_approaching_but_apart_untouched():
    r, vi, vj = pair_state(0.3, overlap=-0.01)  # 1% of a diameter apart
    pos0 = np.array([[0.0, 0.0, 0.0], r])
    vel0 = np.array([vi, vj])
    pos, vel, (n_coll, max_overlap, *_) = collide(pos0, vel0, 0.5)
    assert n_coll == 0 and max_overlap == 0.0
    assert np.array_equal(pos, pos0) and np.array_equal(vel, vel0)


def image_pair(r, vi, vj, lx, ly, offset, xi, yi, z=0.1):
    """Place i at (xi, yi) and j so that its nearest image sits at i + r with velocity vj.

    If that point lies outside the box radially, j itself is the image shifted back by one box:
    the image at +lx of a particle at (x, y) sits at (x + lx, y - offset) and moves with
    vy - 1.5 lx, so j = (x_img - lx, y_img + offset) with vy_j = vy_img + 1.5 lx (and the
    mirror case at -lx). y is then reduced into the box.
    """
    ri = np.array([xi, yi, z])
    img = ri + r
    uj = vj.copy()
    k = 0
    if img[0] >= lx / 2:
        k = 1
    elif img[0] < -lx / 2:
        k = -1
    rj = img.copy()
    rj[0] -= k * lx
    rj[1] += k * offset
    uj[1] += k * SHEAR * lx
    for p in (ri, rj):
        p[1] = (p[1] + ly / 2) % ly - ly / 2
    return ri, rj, uj, k


@pytest.mark.parametrize("epsilon", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("impact", [0.0, 0.6, -0.45])
@pytest.mark.parametrize("side", [1, -1])
@pytest.mark.parametrize("corner", [False, True])
def test_collision_across_sheared_boundary(impact, epsilon, side, corner):
    """The same pair straddling x = +-lx/2 at a time with a shear offset (and at a corner,
    also straddling y = +-ly/2) gives the mid-box result through j's image."""
    t = 0.4371
    offset = ShearingBox(LX, LY).offset(t)
    assert 1.0 < offset < LY - 1.0
    r, vi, vj = pair_state(impact)
    r, vj = side * r, vi + side * (vj - vi)  # mirrored for the face at -lx/2
    vi = vi + [0.0, -SHEAR * side * (LX / 2 - 0.1), 0.0]  # the shear flow near the face
    vj = vj + [0.0, -SHEAR * side * (LX / 2 - 0.1), 0.0]
    yi = side * (LY / 2 - 0.05) if corner else 3.3
    ri, rj, uj, k = image_pair(r, vi, vj, LX, LY, offset, side * (LX / 2 - 0.1), yi)
    assert k == side  # j really sits at the other face
    assert abs(rj[0] - ri[0]) > LX - 1
    pos, vel, (n_coll, max_overlap, *_) = collide([ri, rj], [vi, uj], epsilon, offset)
    assert n_coll == 1
    assert max_overlap == pytest.approx(0.02, abs=1e-12)
    # mid-box reference
    ei, ej, wi, wj = expected_collision(np.zeros(3), r, vi, vj, epsilon)
    # velocity of j's image after: vy_j - k 1.5 lx
    vimg = vel[1] - [0.0, k * SHEAR * LX, 0.0]
    np.testing.assert_allclose(vel[0], wi, rtol=0, atol=1e-12)
    np.testing.assert_allclose(vimg, wj, rtol=0, atol=1e-12)
    np.testing.assert_allclose(vel.sum(0), vi + uj, rtol=0, atol=1e-12)  # momentum
    # positions: j's image relative to i, from the raw coordinates by the image rule
    sep = pos[1] - pos[0] + [k * LX, -k * offset, 0.0]
    sep[1] -= LY * np.round(sep[1] / LY)
    np.testing.assert_allclose(sep, ej - ei, rtol=0, atol=1e-12)
    assert np.linalg.norm(sep) == pytest.approx(D, abs=1e-12)
    shift = pos[0] - ri
    shift[1] -= LY * np.round(shift[1] / LY)
    np.testing.assert_allclose(shift, ei, rtol=0, atol=1e-12)  # i moved back by half the overlap


def test_many_collisions_bookkeeping_and_momentum():
    """A dense random cluster over a corner: total momentum kept, only listed particles
    changed, and their listed old states are their states before."""
    rng = np.random.default_rng(7)
    n = 300
    pos0 = rng.uniform(-1.5, 1.5, (n, 3)) * [1, 1, 0.3]
    pos0[:, 0] += LX / 2
    pos0[:, 1] += LY / 2
    vel0 = rng.normal(0, 0.3, (n, 3))
    vel0[:, 1] -= SHEAR * pos0[:, 0]
    ShearingBox(LX, LY).wrap(pos0, vel0, 2.7)
    offset = ShearingBox(LX, LY).offset(2.7)
    pos, vel, (n_coll, max_overlap, changed, old_pos, old_vel) = collide(
        pos0, vel0, 0.3, offset, sweeps=2)
    assert n_coll > 50
    np.testing.assert_allclose(vel.sum(0), vel0.sum(0), rtol=0, atol=1e-11)
    assert len(set(changed.tolist())) == len(changed)
    np.testing.assert_array_equal(old_pos, pos0[changed])
    np.testing.assert_array_equal(old_vel, vel0[changed])
    same = np.ones(n, bool)
    same[changed] = False
    assert np.array_equal(pos[same], pos0[same]) and np.array_equal(vel[same], vel0[same])
    assert np.all(np.any(pos[changed] != pos0[changed], axis=1))
    _, dist = brute_force_pairs(pos0, LX, LY, offset, D)
    assert max_overlap == pytest.approx(float(np.max(1 - dist / D)), abs=1e-14)


# --- neighbour search ---------------------------------------------------------------------------

def brute_force_pairs(pos, lx, ly, offset, reach):
    """Every pair (i < j) with some image of j closer than reach to i: O(N^2), images
    (k, m), k in -1..1 (positions are in the box), m in -2..2, image (k, m) of j at
    (x_j + k lx, y_j - k offset + m ly, z_j). reach < min(lx, ly)/2, so at most one image
    qualifies. Returns a dict {(i, j): distance}."""
    n = len(pos)
    iu, ju = np.triu_indices(n, 1)
    dr = pos[ju] - pos[iu]
    best = np.full(len(iu), np.inf)
    for k in (-1, 0, 1):
        for m in range(-2, 3):
            d = dr + [k * lx, -k * offset + m * ly, 0.0]
            best = np.minimum(best, np.sqrt(np.einsum("ij,ij->i", d, d)))
    sel = best < reach
    return np.column_stack([iu[sel], ju[sel]]), best[sel]


def clustered(n, lx, ly, offset, rng, spread=1.2):
    """n particles: a quarter uniform, the rest in dense clusters at the four corners and the
    middles of the four edges (wrapped into the box)."""
    centres = [(sx * lx / 2, sy * ly / 2) for sx in (-1, 1) for sy in (-1, 1)]
    centres += [(lx / 2, 0.3 * ly), (-lx / 2, -0.2 * ly), (0.1 * lx, ly / 2), (-0.3 * lx, -ly / 2)]
    pos = np.column_stack([rng.uniform(-lx / 2, lx / 2, n), rng.uniform(-ly / 2, ly / 2, n),
                           rng.normal(0, 0.3, n)])
    c = rng.integers(0, len(centres), n)
    clus = rng.random(n) < 0.75
    for q in np.nonzero(clus)[0]:
        pos[q, :2] = np.array(centres[c[q]]) + rng.uniform(-spread, spread, 2)
    # into the box by the shear rule, so a cluster across x = +-lx/2 stays a cluster of images:
    # leaving through +lx/2 re-enters at x - lx, y + offset
    k = np.floor((pos[:, 0] + lx / 2) / lx)
    pos[:, 0] -= k * lx
    pos[:, 1] += k * offset
    pos[:, 1] = (pos[:, 1] + ly / 2) % ly - ly / 2
    pos[pos[:, 0] >= lx / 2, 0] = -lx / 2
    pos[pos[:, 1] >= ly / 2, 1] = -ly / 2
    return pos


def check_find_pairs(pos, lx, ly, t, reach):
    offset = ShearingBox(lx, ly).offset(t)
    pairs, dist = find_pairs(pos, lx, ly, offset, reach)
    exp_pairs, exp_dist = brute_force_pairs(pos, lx, ly, offset, reach)
    got = {(int(i), int(j)): d for (i, j), d in zip(pairs, dist, strict=True)}
    exp = {(int(i), int(j)): d for (i, j), d in zip(exp_pairs, exp_dist, strict=True)}
    assert len(got) == len(pairs)  # no duplicates
    assert all(i < j for i, j in got)
    assert set(got) == set(exp)
    for key, d in exp.items():
        assert got[key] == pytest.approx(d, abs=1e-12 * (1 + 1.5 * lx * t / ly))
    return len(exp), sum(1 for i, j in exp if abs(pos[i, 0] - pos[j, 0]) > lx / 2)


@pytest.mark.parametrize("t", [0.0, 0.913, 17.3, 4321.0])
def test_find_pairs_equals_brute_force(t):
    rng = np.random.default_rng(int(t * 1000) % 2**32)
    pos = clustered(500, LX, LY, ShearingBox(LX, LY).offset(t), rng)
    n_pairs, n_across = check_find_pairs(pos, LX, LY, t, D)
    assert n_pairs > 300 and n_across > 50  # the test exercises the sheared faces


@settings(max_examples=25, deadline=None)
@given(lx=st.floats(3 * D, 30.0), ly=st.floats(3 * D, 30.0), t=st.floats(0.0, 1e4),
       seed=st.integers(0, 2**32 - 1), reach=st.floats(0.2, 1.0))
def test_find_pairs_property(lx, ly, t, seed, reach):
    reach = min(reach, 0.999 * min(lx, ly) / 3)  # the cells must be at least a reach wide
    rng = np.random.default_rng(seed)
    pos = clustered(300, lx, ly, ShearingBox(lx, ly).offset(t), rng,
                    spread=min(1.2, lx / 4, ly / 4))
    check_find_pairs(pos, lx, ly, t, reach)


def test_find_pairs_in_parallel_is_the_serial_order_and_survives_a_full_buffer():
    """find_pairs scans ranges of i in parallel into per-range buffers: the result must be the
    serial scan's, sorted by i, identical on 1 and 2 threads. A packed clump (every particle
    with more than PAIRS_PER_PARTICLE neighbours within the reach) overflows the first buffers,
    and the doubled retry must still find exactly the brute-force pairs."""
    lx = ly = 12.0
    t = 3.7
    offset = ShearingBox(lx, ly).offset(t)
    rng = np.random.default_rng(11)
    pos = np.column_stack([rng.uniform(-lx / 2, lx / 2, 400), rng.uniform(-ly / 2, ly / 2, 400),
                           rng.normal(0.0, 0.3, 400)])
    reach = 0.999 * lx / 3
    pairs, _ = find_pairs(pos, lx, ly, offset, reach)
    assert len(pairs) > 2 * PAIRS_PER_PARTICLE * len(pos)  # more than any buffer holds
    check_find_pairs(pos, lx, ly, t, reach)
    assert np.all(np.diff(pairs[:, 0]) >= 0)
    one, two = on_one_and_two_threads(lambda: find_pairs(pos, lx, ly, offset, reach))
    assert np.array_equal(one[0], two[0]) and np.array_equal(one[1], two[1])
