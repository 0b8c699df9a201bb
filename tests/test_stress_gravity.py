"""The gravitational pair virial W = [W_xx, W_xy, W_yy] of every gravity solver
(``solver.stress``; kernels/stress.py, kernels/tree.py).

W_ab = - sum_{i<j} G m_i m_j d_a d_b / |d|^3, d = r_j* - r_i through the image of j nearest to
i. Checked against what does not share the kernels' code:
- a Python double sum over explicitly enumerated images, the image picked as the one inside
  the box-sized window centred on i (itself checked against a Python transcription of
  nearest_image's rounding rule), equal and unequal masses, at a nonzero shear offset;
- two particles by hand, one pair straight and one across the radial boundary (the offset's
  sign);
- for a compact cluster, the virial identity W_ab = sum_i m_i r_i,a g_i,b with the solver's
  own accelerations (a pairwise, antisymmetric force; no image involved);
- the tree against the direct sum: to rounding at theta = 0 (every pair counted once), and
  within the tree's own force error at the default theta, where a wrong shear offset is far
  outside that bound;
- the thread count changes no bit; the tree's acc and jerk are the same with and without the
  stress asked for.
direct32's W is the same sum in float32 (stress_direct32): each check holds for it to float32's
rounding (``STRESS_TOL``), and it is not the float64 sum's bits.
"""

import math

import numpy as np
import pytest
from conftest import buildable, on_one_and_two_threads

from ringbox import RingConfig
from ringbox.core import units
from ringbox.core.box import ShearingBox
from ringbox.core.gravity import GRAVITY_SOLVERS
from ringbox.core.kernels.stress import stress_direct, stress_direct32
from ringbox.core.kernels.tree import TREE_THETA, gravity_tree, stress_tree

G = units.G
SHEAR = units.SHEAR
# each check's relative tolerance by the solver's precision: the float64 sums' rounding, and
# float32's (positions rounded to 2^-24 of the box: measured below 4e-7 in these tests)
STRESS_TOL = {"float64": 1e-12, "float32": 5e-6}


def solver(name, n, lx, ly, masses=None, theta=None):
    cls = GRAVITY_SOLVERS[name]
    kw = {} if theta is None else {"tree_theta": theta}
    cfg = RingConfig(n=n, lx=lx, ly=ly, gravity=cls.gravity, gravity_precision=cls.precision,
                     integrator="hermite" if cls.jerk_in_precision else "sei", **kw)
    return cls(cfg, ShearingBox(lx, ly), masses)


def state(n, lx, ly, seed, tilt=0.0, width=1.0):
    """Particles along the tilted line y = tilt x (Gaussian width across it, wrapped into
    the box; z Gaussian), a structure that makes W_xy not small against the diagonal, whereas
    a uniform state leaves it a cancellation residue; velocities a shear flow plus noise."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-lx / 2, lx / 2, n)
    y = tilt * x + rng.normal(0.0, width, n)
    y = (y + ly / 2) % ly - ly / 2
    pos = np.column_stack([x, y, rng.normal(0.0, 0.5, n)])
    vel = rng.normal(0.0, 0.5, (n, 3))
    vel[:, 1] -= SHEAR * x
    return np.ascontiguousarray(pos), np.ascontiguousarray(vel)


def rule_image(d, lx, ly, offset):
    """nearest_image's rule transcribed to Python: (dx, dy, k, m)."""
    dx, dy = d[0], d[1]
    k = -np.rint(dx / lx)
    dx += k * lx
    dy -= k * offset
    m = -np.rint(dy / ly)
    return dx, dy + m * ly, k, m


def window_image(d, lx, ly, offset):
    """The image of separation d inside the box-sized window centred on the source particle:
    enumerated over shifts (k lx, -k offset + m ly); m to +-2 because dy - k offset reaches
    +-2 ly. Exactly one image must be inside (no ties in these states)."""
    inside = [(d[0] + k * lx, d[1] - k * offset + m * ly, k, m)
              for k in (-1, 0, 1) for m in (-2, -1, 0, 1, 2)
              if abs(d[0] + k * lx) < lx / 2 and abs(d[1] - k * offset + m * ly) < ly / 2]
    assert len(inside) == 1, inside
    return inside[0]


def brute_stress(pos, lx, ly, offset, masses):
    """-sum_{i<j} G m_i m_j d_a d_b / |d|^3 over the windowed image, and the per-component
    sum of |terms| (the scale of the rounding)."""
    w = np.zeros(3)
    scale = np.zeros(3)
    n = len(pos)
    for i in range(n):
        for j in range(i + 1, n):
            d = pos[j] - pos[i]
            dx, dy, k, m = window_image(d, lx, ly, offset)
            rx, ry, rk, rm = rule_image(d, lx, ly, offset)
            assert (k, m) == (rk, rm) and math.isclose(dx, rx) and math.isclose(dy, ry)
            r3 = math.sqrt(dx * dx + dy * dy + d[2] * d[2]) ** 3
            term = -G * masses[i] * masses[j] * np.array([dx * dx, dx * dy, dy * dy]) / r3
            w += term
            scale += np.abs(term)
    return w, scale


LX, LY = 12.0, 10.0
T = 0.37  # SHEAR LX T = 6.66: a shear offset well inside (0, LY)
N = 48


@pytest.mark.parametrize("masses", ["equal", "unequal", "equal array"])
@pytest.mark.parametrize("name", ["direct", "direct32"])
def test_direct_stress_is_the_image_sum(name, masses):
    pos, vel = state(N, LX, LY, seed=1, tilt=0.6, width=0.8)
    rng = np.random.default_rng(2)
    m = {"equal": None, "unequal": rng.uniform(0.3, 3.0, N),
         "equal array": np.full(N, 0.7)}[masses]
    s = solver(name, N, LX, LY, m)
    offset = s.box.offset(T)
    assert 0.2 * LY < offset < 0.8 * LY
    w = s.stress(pos, vel, T)
    assert w.shape == (3,) and w.dtype == np.float64
    ref, scale = brute_stress(pos, LX, LY, offset, np.full(N, units.MASS) if m is None else m)
    # W_xy is not a cancellation residue in this state: a relative test holds for all three
    assert np.all(np.abs(ref) > 0.05 * scale)
    assert np.all(np.abs(w - ref) <= STRESS_TOL[s.precision] * np.abs(ref)), (w, ref)
    # teeth: without the shear offset the images differ, and W far outside that tolerance
    ref0, _ = brute_stress(pos, LX, LY, 0.0, np.full(N, units.MASS) if m is None else m)
    assert np.max(np.abs(ref0 - ref) / np.abs(ref)) > 1e-3


@pytest.mark.parametrize("name", ["direct", "direct32", "tree"])
def test_a_pair_by_hand(name):
    lx, ly, t = 40.0, 30.0, 0.9
    s = solver(name, 2, lx, ly)
    offset = s.box.offset(t)  # 1.5 * 40 * 0.9 = 54 = 24 (mod 30)
    gmm = G * units.MASS**2
    # straight: d = (3, 4, 0), |d| = 5
    pos = np.array([[1.0, -2.0, 0.0], [4.0, 2.0, 0.0]])
    vel = np.zeros((2, 3))
    rtol = 1e-14 if s.precision == "float64" else STRESS_TOL["float32"]
    np.testing.assert_allclose(s.stress(pos, vel, t), -gmm * np.array([9, 12, 16]) / 125.0,
                               rtol=rtol)
    # across the radial boundary: j's image from i is at x_j - lx (k = -1), y_j + offset - ly:
    # d = (-1, 2, 0.5), |d| = sqrt(5.25)
    yi = -5.0
    yj = yi + 2.0 - offset + ly
    pos = np.array([[-lx / 2 + 0.5, yi, 0.0], [lx / 2 - 0.5, yj, 0.5]])
    np.testing.assert_allclose(s.stress(pos, vel, t),
                               -gmm * np.array([1.0, -2.0, 4.0]) / 5.25**1.5,
                               rtol=max(rtol, 1e-13))


def cluster(n, seed):
    """A compact clump (radius about 2) in the middle of a 200 x 200 box: no pair is near
    half a box apart, so every nearest image is the particle itself."""
    rng = np.random.default_rng(seed)
    pos = rng.normal(0.0, 1.0, (n, 3)) * np.array([1.0, 0.7, 0.3])
    pos[:, 0] += 0.4 * pos[:, 1]  # an off-diagonal part
    return pos, rng.normal(0.0, 0.5, (n, 3))


@pytest.mark.parametrize("masses", ["equal", "unequal"])
@pytest.mark.parametrize("name,tol", [("direct", 1e-13), ("direct32", 2e-6)])
def test_compact_cluster_virial_identity(name, tol, masses):
    """W_ab = sum_i m_i r_i,a g_i,b for a pairwise force (i's and j's terms add up to
    -G m_i m_j d_a d_b / |d|^3), from the solver's own acc (float32 for direct32: its
    tolerance is that of the float32 field; measured 1e-15 and 2.6e-7)."""
    n, side = 300, 200.0
    pos, vel = cluster(n, seed=3)
    m = None if masses == "equal" else np.random.default_rng(4).uniform(0.5, 2.0, n)
    s = solver(name, n, side, side, m)
    t = 0.41
    g = s.acc(pos, vel, t)
    mi = np.full(n, units.MASS) if m is None else m
    virial = np.array([np.sum(mi * pos[:, 0] * g[:, 0]), np.sum(mi * pos[:, 0] * g[:, 1]),
                       np.sum(mi * pos[:, 1] * g[:, 1])])
    w = s.stress(pos, vel, t)
    assert np.all(np.abs(w - virial) <= tol * np.abs(w)), (w, virial)
    # and the symmetric partner: sum m y g_x is W_xy too
    assert abs(np.sum(mi * pos[:, 1] * g[:, 0]) - w[1]) <= tol * abs(w[1])


@pytest.mark.parametrize("masses", ["equal", "unequal"])
def test_direct_stress_is_thread_count_independent(masses):
    pos, _ = state(1501, 61.0, 47.0, seed=5, tilt=0.3)  # odd N: the middle row alone
    m = None if masses == "equal" else np.random.default_rng(6).uniform(0.5, 2.0, len(pos))
    gm2 = G * units.MASS**2 if m is None else G
    for kernel in (stress_direct, stress_direct32):
        one, two = on_one_and_two_threads(
            lambda k=kernel: k(pos, 61.0, 47.0, 15.95, gm2, m))
        assert np.array_equal(one, two), kernel.__name__


@pytest.mark.parametrize("masses", ["equal", "unequal"])
def test_float32_stress_is_the_float64_sum_to_float32_rounding(masses):
    """stress_direct32 on a wake-like state of N 1501: within float32's rounding of the exact
    sum (measured 2e-8-1e-7 of the largest component), and not its bits."""
    lx, ly, offset = 61.0, 47.0, 15.95
    pos, _ = state(1501, lx, ly, seed=7, tilt=0.3)
    m = None if masses == "equal" else np.random.default_rng(8).uniform(0.5, 2.0, len(pos))
    gm2 = G * units.MASS**2 if m is None else G
    exact = stress_direct(pos, lx, ly, offset, gm2, m)
    w32 = stress_direct32(pos, lx, ly, offset, gm2, m)
    err = np.abs(w32 - exact) / np.max(np.abs(exact))
    assert np.all(err <= 1e-6), err
    assert not np.array_equal(w32, exact)


# the tree against the direct sum: a wake-like state (tilted crests) in a box whose offset
# matters, as in tests/test_tree.py
TLX, TLY, TT = 61.0, 47.0, 5.3


def wakes(n, seed, crests=3, width=1.0):
    rng = np.random.default_rng(seed)
    y = rng.uniform(-TLY / 2, TLY / 2, n)
    xc = (rng.integers(0, crests, n) + 0.5) * TLX / crests - TLX / 2
    x = (xc + 2.0 * np.sin(2 * np.pi * y / TLY) + y * math.tan(math.radians(20.0))
         + rng.normal(0.0, width, n))
    x = (x + TLX / 2) % TLX - TLX / 2
    pos = np.column_stack([x, y, rng.normal(0.0, 0.5, n)])
    vel = rng.normal(0.0, 0.5, pos.shape)
    vel[:, 1] -= SHEAR * x
    return np.ascontiguousarray(pos), np.ascontiguousarray(vel)


@pytest.mark.parametrize("masses", ["equal", "unequal"])
def test_tree_stress_at_theta_zero_is_the_direct_sum(masses):
    pos, vel = wakes(1500, seed=7)
    m = None if masses == "equal" else np.random.default_rng(8).uniform(0.5, 2.0, len(pos))
    ref = solver("direct", len(pos), TLX, TLY, m).stress(pos, vel, TT)
    for leaf_size in (1, 4, 32):
        off = ShearingBox(TLX, TLY).offset(TT)
        gm2 = G * units.MASS**2 if m is None else G
        w = stress_tree(pos, vel, TLX, TLY, off, gm2, 0.0, leaf_size, masses=m)
        np.testing.assert_allclose(w, ref, rtol=1e-12)


@pytest.mark.parametrize("masses", ["equal", "unequal"])
def test_tree_stress_within_the_tree_force_error(masses):
    """At the default theta every component of W is within the median per-particle force
    error of the same tree, relative to |W| (measured: up to 0.52 of it on this state; other
    states reach 2x it, docs/validation/gravity_stress.md); a wrong shear offset is 10x
    outside (measured 30x)."""
    pos, vel = wakes(3000, seed=9)
    n = len(pos)
    m = None if masses == "equal" else np.random.default_rng(10).uniform(0.5, 2.0, n)
    tree = solver("tree", n, TLX, TLY, m)
    direct = solver("direct", n, TLX, TLY, m)
    assert tree.theta == TREE_THETA
    ref = direct.stress(pos, vel, TT)
    w = tree.stress(pos, vel, TT)
    g_ref = direct.acc(pos, vel, TT)
    g = tree.acc(pos, vel, TT)
    acc_err = np.median(np.linalg.norm(g - g_ref, axis=1) / np.linalg.norm(g_ref, axis=1))
    size = np.max(np.abs(ref))
    err = np.abs(w - ref) / size
    assert np.all(err < acc_err), (err, acc_err)
    wrong = stress_direct(pos, TLX, TLY, 0.0, direct.gm2, *direct.mass_args)
    assert np.max(np.abs(wrong - ref) / size) > 10 * acc_err


def test_tree_field_is_the_same_with_the_stress_asked():
    """The stress rows are extra sums beside the field's: acc and jerk are the same to
    rounding (the walk with stress is compiled apart, and the compiler may order the field's
    sums otherwise there; the walk without stress keeps its bits, which tests/test_golden.py
    holds), and the stress rows are independent of the thread count."""
    pos, vel = wakes(4000, seed=11)
    off = ShearingBox(TLX, TLY).offset(TT)

    def field(with_stress):
        acc, jerk = np.empty_like(pos), np.empty_like(pos)
        rows = np.empty((len(pos), 3)) if with_stress else None
        gravity_tree(pos, vel, TLX, TLY, off, 1.5, acc, jerk, TREE_THETA, stress=rows)
        return acc, jerk, rows

    a0, j0, _ = field(False)
    a1, j1, rows = field(True)
    scale_a = np.linalg.norm(a0, axis=1, keepdims=True)
    scale_j = np.linalg.norm(j0, axis=1, keepdims=True)
    assert np.all(np.abs(a1 - a0) <= 1e-13 * scale_a)
    assert np.all(np.abs(j1 - j0) <= 1e-13 * scale_j)
    one, two = on_one_and_two_threads(lambda: field(True)[2])
    assert np.array_equal(one, two) and np.array_equal(one, rows)


@pytest.mark.parametrize("name", sorted(GRAVITY_SOLVERS))
def test_every_solver_has_a_stress(name):
    buildable(GRAVITY_SOLVERS[name])
    pos, vel = state(200, 30.0, 34.0, seed=12, tilt=0.5)
    s = solver(name, len(pos), 30.0, 34.0)
    w = s.stress(pos, vel, 2.3)
    assert w.shape == (3,) and w.dtype == np.float64
    if not s.active:
        assert not np.any(w)
        return
    ref = solver("direct", len(pos), 30.0, 34.0).stress(pos, vel, 2.3)
    # the tree's error at its default theta; the float64 or float32 sum for the others
    tol = (1e-2 if GRAVITY_SOLVERS[name].gravity == "tree"
           else STRESS_TOL[GRAVITY_SOLVERS[name].precision])
    assert np.all(np.abs(w - ref) <= tol * np.max(np.abs(ref)))
