"""The tree's quadrupole walk (multipole="quadrupole": kernels/tree_build.py node_quadrupoles,
kernels/tree_walk.py _sum_quad) against what is known exactly:
- each node's quadrupole, built from its children by the parallel-axis rule, is its particles'
  own (brute force, equal and unequal masses);
- the expansion of one distant clump: its error against the clump's exact field falls at
  least one order of size / distance faster than the monopole's (size / distance)^2;
- theta 0 takes no node whole: the direct sum to rounding;
- at the same theta it is more accurate than the monopole walk on wake-like states; it counts
  every particle once; float32 lists are within float32's rounding of its float64 walk; the
  thread count changes no bit;
- through the solver: gravity="tree" with tree_multipole="quadrupole" runs under SEI and
  resumes bit for bit; Hermite (which needs the jerk) is refused with a clear error.
"""

import numpy as np
import pytest
from conftest import on_one_and_two_threads
from test_tree import (
    GM,
    LX,
    LY,
    OFFSET,
    STATES,
    clumped_state,
    direct,
    errors,
    run_and_resume,
)

from ringbox import RingConfig, Simulation
from ringbox.core.config import ConfigError
from ringbox.core.kernels.gravity import gravity_direct
from ringbox.core.kernels.tree import (
    build_tree,
    gravity_tree_acc,
    gravity_tree_acc32,
    node_quadrupoles,
    tree_stats,
)
from ringbox.core.kernels.tree_build import _CNT, _END, _START
from ringbox.core.kernels.tree_walk import _sum_quad


def acc_of(pos, vel, theta, multipole, masses=None, kernel=gravity_tree_acc):
    a = np.full_like(pos, np.nan)
    kernel(pos, vel, LX, LY, OFFSET, GM, a, theta, 16, masses=masses, multipole=multipole)
    return a


def brute_quadrupole(p, w):
    c = (w[:, None] * p).sum(axis=0) / w.sum()
    d = p - c
    q = 3.0 * np.einsum("p,pa,pb->ab", w, d, d) - np.eye(3) * (w * (d * d).sum(axis=1)).sum()
    return q[[0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]]


@pytest.mark.parametrize("with_masses", [False, True])
def test_node_quadrupoles_are_their_particles(with_masses):
    pos, vel = clumped_state(3000, seed=11)
    masses = np.random.default_rng(11).lognormal(0.0, 0.5, len(pos)) if with_masses else None
    _, s, node_i, node_f, _, ws = build_tree(pos, vel, LX, LY, 0.5, 16, masses)
    q = node_quadrupoles(s, node_i, node_f, ws)
    w_all = np.ones(s.shape[1]) if ws is None else ws
    scale = np.abs(q).max()
    for nd in range(len(node_i)):
        a, b = node_i[nd, _START], node_i[nd, _END]
        p, w = s[:3, a:b].T, w_all[a:b]
        np.testing.assert_allclose(q[nd], brute_quadrupole(p, w), rtol=0, atol=1e-10 * scale)
        assert abs(q[nd, 0] + q[nd, 3] + q[nd, 5]) <= 1e-10 * scale  # traceless
        assert node_f[nd, _CNT] == pytest.approx(w.sum())


def test_expansion_of_one_clump_converges_one_order_faster():
    rng = np.random.default_rng(12)
    clump = rng.normal(0.0, 1.0, (200, 3)) * [1.0, 0.6, 0.3]  # anisotropic: Q is large
    w = rng.uniform(0.5, 1.5, len(clump))
    c = (w[:, None] * clump).sum(axis=0) / w.sum()
    q = brute_quadrupole(clump, w)
    entry = np.zeros((9, 1))
    entry[:3, 0], entry[3, 0], entry[4:, 0] = c, w.sum(), q[:5]
    direction = np.array([0.6, 0.7, 0.39])
    direction /= np.linalg.norm(direction)
    mono_err, quad_err = [], []
    for dist in (20.0, 40.0, 80.0):
        x = c - dist * direction  # the member; d = centre - member
        d = clump - x
        exact = (w[:, None] * d / np.linalg.norm(d, axis=1, keepdims=True) ** 3).sum(axis=0)
        dc = c - x
        mono = w.sum() * dc / np.linalg.norm(dc) ** 3
        quad = np.array(_sum_quad(x[0], x[1], x[2], entry, 1))
        mono_err.append(np.linalg.norm(mono - exact) / np.linalg.norm(exact))
        quad_err.append(np.linalg.norm(quad - exact) / np.linalg.norm(exact))
    mono_slope = np.polyfit(np.log([20, 40, 80]), np.log(mono_err), 1)[0]
    quad_slope = np.polyfit(np.log([20, 40, 80]), np.log(quad_err), 1)[0]
    assert mono_slope == pytest.approx(-2.0, abs=0.2)
    assert quad_slope < mono_slope - 0.8  # the next term, the octupole's, or beyond
    assert quad_err[0] < 0.2 * mono_err[0]


@pytest.mark.parametrize("kind", STATES)
def test_theta_zero_is_the_direct_sum(kind):
    pos, vel = STATES[kind](600, seed=13)
    ref, _ = direct(pos, vel)
    for kernel in (gravity_tree_acc, gravity_tree_acc32):
        a = acc_of(pos, vel, 0.0, "quadrupole", kernel=kernel)
        tol = 1e-12 if kernel is gravity_tree_acc else 1e-4
        assert np.max(errors(a, ref)) < tol


@pytest.mark.parametrize("kind", STATES)
def test_more_accurate_than_the_monopole_at_the_same_theta(kind):
    pos, vel = STATES[kind](3000, seed=14)
    masses = np.random.default_rng(14).lognormal(0.0, 0.5, len(pos))
    for m in (None, masses):
        ref = np.empty_like(pos)
        gravity_direct(pos, vel, LX, LY, OFFSET, GM, ref, np.empty_like(pos),
                       *(() if m is None else (m,)))
        for theta in (0.5, 0.8):
            em = errors(acc_of(pos, vel, theta, "monopole", m), ref)
            eq = errors(acc_of(pos, vel, theta, "quadrupole", m), ref)
            assert np.median(eq) < 0.6 * np.median(em)
            assert np.percentile(eq, 99) < np.percentile(em, 99)


@pytest.mark.parametrize("theta", [0.5, 1.0])
def test_every_particle_counted_once_and_the_same_work(theta):
    pos, vel = clumped_state(2000, seed=15)
    mono = tree_stats(pos, vel, LX, LY, OFFSET, theta, 16)
    quad = tree_stats(pos, vel, LX, LY, OFFSET, theta, 16, multipole="quadrupole")
    assert np.all(quad[:, 4] == len(pos))
    assert np.array_equal(mono[:, :4], quad[:, :4])  # the same nodes, lists and cuts


def test_float32_lists_within_float32_rounding():
    pos, vel = clumped_state(2500, seed=16)
    a64 = acc_of(pos, vel, 0.7, "quadrupole")
    a32 = acc_of(pos, vel, 0.7, "quadrupole", kernel=gravity_tree_acc32)
    e = errors(a32, a64)
    assert np.median(e) < 1e-6 and e.max() < 1e-3
    assert np.median(e) > 1e-9


def test_thread_count_independent():
    pos, vel = clumped_state(4000, seed=17)
    one, two = on_one_and_two_threads(lambda: acc_of(pos, vel, 0.7, "quadrupole"))
    assert np.array_equal(one, two)


def test_config_choices_are_the_kernels():
    from ringbox.core.config import DEFAULT_TREE_MULTIPOLE, TREE_MULTIPOLE_CHOICES
    from ringbox.core.kernels.tree import MULTIPOLES

    assert TREE_MULTIPOLE_CHOICES == MULTIPOLES
    assert RingConfig(gravity="tree").tree_multipole == DEFAULT_TREE_MULTIPOLE == MULTIPOLES[0]


def test_unknown_multipole_is_refused():
    pos, vel = clumped_state(100, seed=18)
    with pytest.raises(ValueError, match="multipole"):
        acc_of(pos, vel, 0.5, "octupole")


# large enough that nodes are taken whole (at N 200 in 30 x 30 none is, at theta 0.7)
SMALL = dict(n=1500, lx=90.0, ly=90.0, rh_ratio=0.82, epsilon=0.5, gravity="tree",
             integrator="sei", tree_multipole="quadrupole", tree_theta=0.7, collisions=True,
             sample_every=0.01, checkpoint_every=0.02)


def test_hermite_with_quadrupoles_is_refused():
    with pytest.raises(ConfigError, match="tree_multipole"):
        RingConfig(**{**SMALL, "integrator": "hermite"})
    with pytest.raises(ConfigError, match="tree_multipole"):
        RingConfig(**{**SMALL, "tree_multipole": "octupole"})


def test_simulation_runs_and_resumes_bit_for_bit(tmp_path):
    ref, _, _ = run_and_resume(SMALL, tmp_path)
    assert ref.config["tree_multipole"] == "quadrupole"
    last = ref.snapshot(-1)
    whole = tree_stats(last.pos, last.vel, SMALL["lx"], SMALL["ly"], 0.0, SMALL["tree_theta"])
    assert whole[:, 0].mean() > 10  # nodes taken whole: the quadrupoles act
    # the quadrupoles are used: the monopole walk at the same theta gives other bits
    mono = Simulation(RingConfig(**{**SMALL, "tree_multipole": "monopole"}, orbits=0.04)).run(
        output=tmp_path / "mono.h5")
    assert not np.array_equal(mono.snapshot(-1).pos, last.pos)
