"""Barnes-Hut tree gravity (kernels/tree.py) against the direct nearest-image sum.

The direct kernel is itself checked against explicit image enumeration (test_gravity.py). Here:
- theta = 0 opens every node, so the tree must be the direct sum to rounding (1e-12), which
  holds only if every particle is counted exactly once at its nearest image;
- each particle is counted exactly once at every theta (the walk's own count of the particles
  it took, whole nodes, split nodes and single ones, is N for every row);
- at the default theta the error stays within what docs/performance/tree_accuracy.md states,
  and a wrong image shift (offset 0) is far outside it, so the comparison has teeth;
- the acceleration-only walk (SEI's) is the full walk's acceleration to rounding, with equal and
  unequal masses, at theta 0 and at the default; with its lists in float32 (tree32), within
  float32's rounding of it, and of the direct sum at theta 0;
- the result does not depend on the thread count; a Simulation with gravity="tree" runs and
  resumes bit for bit.
States: random with many particles near faces and corners, and clumped (tilted sinusoidal
crests, as wakes are), at a nonzero shear offset.
"""

import math

import numpy as np
import pytest
from conftest import on_one_and_two_threads

from ringbox import RingConfig, Simulation, open_run
from ringbox.core.box import ShearingBox
from ringbox.core.config import DEFAULT_TREE_THETA
from ringbox.core.kernels.gravity import gravity_direct
from ringbox.core.kernels.tree import (
    TREE_THETA,
    TreeWork,
    build_tree,
    gravity_tree,
    gravity_tree_acc,
    gravity_tree_acc32,
    stress_tree,
    tree_stats,
)

SHEAR = 1.5
GM = 1.5
LX, LY = 61.0, 47.0
T = 5.3  # 1.5 LX T = 484.95 = 15.95 (mod 47): a nonzero shear offset
OFFSET = ShearingBox(LX, LY).offset(T)

# stated errors at the default theta (docs/performance/tree_accuracy.md gives the measured
# ones); per-particle |a_tree - a_direct| / |a_direct|, median and 99th percentile
ACC_MEDIAN, ACC_P99 = 0.02, 0.15
JERK_MEDIAN, JERK_P99 = 0.05, 0.6


def _with_velocities(pos, rng):
    vel = rng.normal(0.0, 0.5, pos.shape)
    vel[:, 1] -= SHEAR * pos[:, 0]
    return np.ascontiguousarray(pos), np.ascontiguousarray(vel)


def random_state(n, seed, lx=LX, ly=LY):
    """Uniform in the box, a third of the particles within 1 of a face, a few at the corners."""
    rng = np.random.default_rng(seed)
    pos = np.column_stack([rng.uniform(-lx / 2, lx / 2, n), rng.uniform(-ly / 2, ly / 2, n),
                           rng.normal(0.0, 0.7, n)])
    edge = rng.random(n) < 1 / 3
    side = rng.choice([-1.0, 1.0], n)
    on_x = rng.random(n) < 0.5
    pos[edge & on_x, 0] = side[edge & on_x] * (lx / 2 - rng.uniform(0, 1, (edge & on_x).sum()))
    pos[edge & ~on_x, 1] = side[edge & ~on_x] * (ly / 2 - rng.uniform(0, 1,
                                                                     (edge & ~on_x).sum()))
    corners = np.array([[-lx / 2, -ly / 2], [np.nextafter(lx / 2, 0), -ly / 2],
                        [-lx / 2, np.nextafter(ly / 2, 0)], [lx / 2 - 0.3, ly / 2 - 0.2]])
    pos[:4, :2] = corners
    return _with_velocities(pos, rng)


def clumped_state(n, seed, lx=LX, ly=LY, crests=3, width=1.0):
    """Particles on tilted sinusoidal crests (a wake-like state): x = x_c + A sin(2 pi y / ly)
    + y tan(20 deg) + Gaussian width, for crests x_c spaced lx / crests, wrapped into the box."""
    rng = np.random.default_rng(seed)
    y = rng.uniform(-ly / 2, ly / 2, n)
    xc = (rng.integers(0, crests, n) + 0.5) * lx / crests - lx / 2
    x = xc + 2.0 * np.sin(2 * np.pi * y / ly) + y * math.tan(math.radians(20.0))
    x += rng.normal(0.0, width, n)
    x = (x + lx / 2) % lx - lx / 2
    pos = np.column_stack([x, y, rng.normal(0.0, 0.5, n)])
    return _with_velocities(pos, rng)


def direct(pos, vel, offset=OFFSET, lx=LX, ly=LY):
    acc, jerk = np.full_like(pos, np.nan), np.full_like(pos, np.nan)
    gravity_direct(pos, vel, lx, ly, offset, GM, acc, jerk)
    return acc, jerk


def tree(pos, vel, theta, leaf_size=32, offset=OFFSET, lx=LX, ly=LY):
    acc, jerk = np.full_like(pos, np.nan), np.full_like(pos, np.nan)
    gravity_tree(pos, vel, lx, ly, offset, GM, acc, jerk, theta, leaf_size)
    return acc, jerk


def errors(a, b):
    """Per-particle |a_i - b_i| / |b_i|."""
    return np.linalg.norm(a - b, axis=1) / np.linalg.norm(b, axis=1)


STATES = {"random": random_state, "clumped": clumped_state}


@pytest.mark.parametrize("leaf_size", [1, 4, 32])
@pytest.mark.parametrize("kind", STATES)
def test_theta_zero_is_the_direct_sum(kind, leaf_size):
    pos, vel = STATES[kind](600, seed=1)
    acc, jerk = direct(pos, vel)
    acc_t, jerk_t = tree(pos, vel, 0.0, leaf_size)
    assert np.max(errors(acc_t, acc)) < 1e-12
    assert np.max(errors(jerk_t, jerk)) < 1e-12


@pytest.mark.parametrize("theta", [0.2, 0.5, 1.0])
@pytest.mark.parametrize("leaf_size", [1, 4, 32])
@pytest.mark.parametrize("kind", STATES)
def test_every_particle_counted_exactly_once(kind, leaf_size, theta):
    pos, vel = STATES[kind](1500, seed=2)
    stats = tree_stats(pos, vel, LX, LY, OFFSET, theta, leaf_size)
    assert np.all(stats[:, 4] == len(pos))
    if theta >= 0.5 and leaf_size <= 4:
        assert stats[:, 1].sum() > 0  # the edge splits were exercised


@pytest.mark.parametrize("kind", STATES)
def test_default_theta_within_the_stated_error(kind):
    pos, vel = STATES[kind](3000, seed=3)
    acc, jerk = direct(pos, vel)
    acc_t, jerk_t = tree(pos, vel, TREE_THETA)
    ea, ej = errors(acc_t, acc), errors(jerk_t, jerk)
    assert np.median(ea) < ACC_MEDIAN and np.percentile(ea, 99) < ACC_P99
    assert np.median(ej) < JERK_MEDIAN and np.percentile(ej, 99) < JERK_P99
    # teeth: the direct field with the wrong image shift is far outside those bounds
    acc0, _ = direct(pos, vel, offset=0.0)
    assert np.percentile(errors(acc0, acc), 99) > 3 * ACC_P99


def test_error_falls_with_theta():
    pos, vel = clumped_state(3000, seed=4)
    acc, _ = direct(pos, vel)
    med = [np.median(errors(tree(pos, vel, th)[0], acc)) for th in (1.0, 0.5, 0.25)]
    assert med[0] > 2 * med[1] > 4 * med[2]


@pytest.mark.parametrize("theta", [0.0, TREE_THETA, 1.0])
@pytest.mark.parametrize("kind", STATES)
def test_acceleration_only_walk_is_the_full_walks_acceleration(kind, theta):
    pos, vel = STATES[kind](2500, seed=8)
    masses = np.random.default_rng(8).lognormal(0.0, 0.5, len(pos))
    for m in (None, masses):
        acc, jerk = np.empty_like(pos), np.empty_like(pos)
        gravity_tree(pos, vel, LX, LY, OFFSET, GM, acc, jerk, theta, 16, masses=m)
        acc_only = np.full_like(pos, np.nan)
        gravity_tree_acc(pos, vel, LX, LY, OFFSET, GM, acc_only, theta, 16, masses=m)
        # the same terms summed in the same order; only fastmath's freedom differs
        assert np.max(errors(acc_only, acc)) < 1e-13
        if theta == 0.0:
            ref = np.empty_like(pos)
            if m is None:
                gravity_direct(pos, vel, LX, LY, OFFSET, GM, ref, np.empty_like(pos))
            else:
                gravity_direct(pos, vel, LX, LY, OFFSET, GM, ref, np.empty_like(pos), m)
            assert np.max(errors(acc_only, ref)) < 1e-12


@pytest.mark.parametrize("theta", [0.0, TREE_THETA])
@pytest.mark.parametrize("kind", STATES)
def test_float32_lists_are_the_float64_walk_to_float32_rounding(kind, theta):
    pos, vel = STATES[kind](2500, seed=9)
    masses = np.random.default_rng(9).lognormal(0.0, 0.5, len(pos))
    for m in (None, masses):
        a64, a32 = np.empty_like(pos), np.full_like(pos, np.nan)
        gravity_tree_acc(pos, vel, LX, LY, OFFSET, GM, a64, theta, 16, masses=m)
        gravity_tree_acc32(pos, vel, LX, LY, OFFSET, GM, a32, theta, 16, masses=m)
        e = errors(a32, a64)
        # float32's 6e-8 per operation over a list of about a thousand terms (measured: median
        # 1.5e-7, max 1e-5 at N 5052-21290), far below the tree's own error (ACC_MEDIAN)
        assert np.median(e) < 1e-6 and e.max() < 1e-3
        assert np.median(e) > 1e-9  # it is float32: not the float64 walk itself


def test_a_reused_work_changes_no_bit():
    """A solver keeps its build's large arrays in a TreeWork from one step to the next: every
    walk with it equals the walk with fresh arrays, bit for bit, whatever was built with it
    before (another N, the split data with and without velocities, masses), and a build of
    the same shape reuses the arrays themselves."""
    work = TreeWork()
    masses = np.random.default_rng(12).lognormal(0.0, 0.5, 2500)
    for n, m in ((2500, None), (1800, None), (2500, masses), (2500, None)):
        pos, vel = clumped_state(n, seed=n)
        fresh, kept = {}, {}
        for out, w in ((fresh, None), (kept, work)):
            acc, jerk = np.empty_like(pos), np.empty_like(pos)
            gravity_tree(pos, vel, LX, LY, OFFSET, GM, acc, jerk, TREE_THETA, 16, masses=m,
                         work=w)
            out["acc, jerk"] = (acc, jerk)
            for name, kernel in (("acc", gravity_tree_acc), ("acc32", gravity_tree_acc32)):
                a = np.empty_like(pos)
                kernel(pos, vel, LX, LY, OFFSET, GM, a, TREE_THETA, 16, masses=m, work=w)
                out[name] = a
            out["stress"] = stress_tree(pos, vel, LX, LY, OFFSET, GM, TREE_THETA, 16,
                                        masses=m, work=w)
        for key in fresh:
            assert np.array_equal(np.asarray(fresh[key]), np.asarray(kept[key])), key
    pos, vel = clumped_state(2500, seed=2500)
    first = build_tree(pos, vel, LX, LY, TREE_THETA, 16, velocities=False, work=work)
    again = build_tree(pos, vel, LX, LY, TREE_THETA, 16, velocities=False, work=work)
    assert all(a is b for a, b in zip(first[4], again[4], strict=True))
    assert first[4][2].shape[3] == 3  # positions alone: the walks without the jerk read no more


_FRESH_OR_CACHED = """
import sys, numpy as np
from ringbox.core.kernels.tree import gravity_tree_acc
rng = np.random.default_rng(3)
pos = np.column_stack([rng.uniform(-20, 20, 3000), rng.uniform(-20, 20, 3000),
                       rng.normal(0, 0.5, 3000)])
acc = np.empty_like(pos)
gravity_tree_acc(pos, rng.normal(0, 1, (3000, 3)), 40.0, 40.0, 12.0, 1.0, acc)
np.save(sys.argv[1], acc)
"""


def test_a_walk_loaded_from_numbas_cache_is_the_compiled_one(tmp_path):
    """The walk compiled in a process and the walk loaded from numba's cache by the next give
    the same bits (tree_walk.walk loads _walk_group first; without it they differed by 1e-17
    of |a| in 2893 of 9000 values at N 3000): two processes, one fresh cache."""
    import os
    import subprocess
    import sys

    script = tmp_path / "walk.py"
    script.write_text(_FRESH_OR_CACHED)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    for name in ("fresh.npy", "cached.npy"):
        subprocess.run([sys.executable, str(script), str(tmp_path / name)], env=env,
                       check=True)
    assert np.array_equal(np.load(tmp_path / "fresh.npy"), np.load(tmp_path / "cached.npy"))


def test_thread_count_independent():
    pos, vel = clumped_state(4000, seed=5)
    one, two = on_one_and_two_threads(lambda: tree(pos, vel, TREE_THETA))
    assert np.array_equal(one[0], two[0]) and np.array_equal(one[1], two[1])


def lattice_state(nx, ny, seed, lx=LX, ly=LY):
    """A regular grid (spacings lx / nx, ly / ny, nx and ny even): many separations are half a
    box side to rounding, so the nearest-image rule decides ties at the window edges, where the
    group walk cuts nodes by each member's own edge."""
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid((np.arange(nx) + 0.5) * lx / nx - lx / 2,
                         (np.arange(ny) + 0.5) * ly / ny - ly / 2, indexing="ij")
    pos = np.column_stack([gx.ravel(), gy.ravel(), rng.normal(0.0, 0.3, nx * ny)])
    return _with_velocities(pos, rng)


@pytest.mark.parametrize("offset", [0.0, OFFSET])
@pytest.mark.parametrize("leaf_size", [4, 32, 128])
def test_ties_at_the_window_edges(leaf_size, offset):
    """Counted once at every theta, and the direct sum at theta 0, with particles on the
    window edges of others (shear offset 0 puts y ties exactly on the grid too)."""
    pos, vel = lattice_state(40, 30, seed=7)
    for theta in (0.3, 0.5, 1.0):
        stats = tree_stats(pos, vel, LX, LY, offset, theta, leaf_size)
        assert np.all(stats[:, 4] == len(pos)), theta
    acc, jerk = direct(pos, vel, offset=offset)
    acc_t, jerk_t = tree(pos, vel, 0.0, leaf_size, offset=offset)
    assert np.max(errors(acc_t, acc)) < 1e-12 and np.max(errors(jerk_t, jerk)) < 1e-12


def test_predicted_positions_just_outside_the_box():
    """The Hermite predictor hands the kernel unwrapped positions, a little outside."""
    pos, vel = random_state(600, seed=6)
    pos[:50, 0] += np.sign(pos[:50, 0]) * 0.4
    pos[50:100, 1] += np.sign(pos[50:100, 1]) * 0.4
    acc, jerk = direct(pos, vel)
    acc_t, jerk_t = tree(pos, vel, 0.0, 4)
    assert np.max(errors(acc_t, acc)) < 1e-12 and np.max(errors(jerk_t, jerk)) < 1e-12


def test_config_default_is_the_kernel_default():
    assert DEFAULT_TREE_THETA == TREE_THETA
    assert RingConfig(gravity="tree").tree_theta == TREE_THETA


SMALL = dict(n=200, lx=30.0, ly=30.0, rh_ratio=0.82, epsilon=0.5, gravity="tree",
             collisions=True, sample_every=0.01, checkpoint_every=0.02)


def run_and_resume(small, tmp_path):
    """(a run of 0.04 t_K, the same run stopped at 0.02 and resumed to 0.04, its file): both
    checked to run with collisions and to agree bit for bit (timeseries, last snapshot)."""
    ref = Simulation(RingConfig(**small, orbits=0.04)).run(output=tmp_path / "full.h5")
    ts = ref.timeseries
    assert np.all(np.isfinite(ts["vx_rms"])) and ts["n_collisions"].sum() > 0
    path = tmp_path / "part.h5"
    Simulation(RingConfig(**small, orbits=0.02)).run(output=path)
    run = Simulation.resume(path).run(orbits=0.04)
    for name in ts:
        assert np.array_equal(run.timeseries[name], ts[name], equal_nan=True), name
    assert np.array_equal(run.snapshot(-1).pos, ref.snapshot(-1).pos)
    assert np.array_equal(run.snapshot(-1).vel, ref.snapshot(-1).vel)
    return ref, run, path


def test_simulation_with_tree_runs_and_resumes_bit_for_bit(tmp_path):
    ref, _, path = run_and_resume(SMALL, tmp_path)
    assert ref.config["gravity"] == "tree"
    assert np.array_equal(open_run(path).checkpoint["g"], ref.checkpoint["g"])
