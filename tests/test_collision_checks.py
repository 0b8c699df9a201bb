"""Collision checks within an SEI step (``collision_checks``, integrators/sei.py) and the step's
candidate list (core/contacts.py).

What is known exactly: two layers of spheres that close by 2.6 diameters a step pass through
each other unseen with one check a step, and bounce, every pair, with four; momentum is
conserved to round-off; the candidate list holds every pair that overlaps at any check (a brute
force over all pairs and their images), and searches again when particles outrun the skin; the
checks fall at h/c, ..., h; one check a step is the step there was before the option (the golden
runs test its bits).
"""

from __future__ import annotations

import numpy as np
import pytest

from ringbox import RingConfig, Simulation, open_run
from ringbox.core.box import ShearingBox
from ringbox.core.config import ConfigError
from ringbox.core.contacts import ContactList
from ringbox.core.kernels.collisions import find_pairs, largest_drift
from ringbox.core.units import SHEAR

R_P = 0.5 / 0.82  # r_p of rh_ratio 0.82
D = 2 * R_P


def two_layers(side=12, gap=None, closing=None, h=None):
    """Two square grids of side x side spheres, one above the other (centres at z = +-gap/2),
    closing at ``closing`` (each layer moves at closing / 2), with the shear flow's velocity:
    the pairs above one another close head-on."""
    spacing = 1.5 * D
    lx = ly = side * spacing
    g = (np.arange(side) + 0.5) * spacing - lx / 2
    gx, gy = np.meshgrid(g, g, indexing="ij")
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    n = len(xy)
    pos = np.zeros((2 * n, 3))
    vel = np.zeros((2 * n, 3))
    for k, sign in enumerate((1, -1)):
        pos[k * n:(k + 1) * n, :2] = xy
        pos[k * n:(k + 1) * n, 2] = sign * gap / 2
        vel[k * n:(k + 1) * n, 2] = -sign * closing / 2
    vel[:, 1] = -SHEAR * pos[:, 0]
    return pos, vel, lx, ly


def layer_sim(checks, h):
    """The two layers 1.4 diameters apart (centre to centre), closing by 2.6 diameters a step,
    no gravity: at the step's end they would be 1.2 diameters apart the other way round."""
    closing = 2.6 * D / h
    pos, vel, lx, ly = two_layers(gap=1.4 * D, closing=closing)
    cfg = RingConfig(n=len(pos), lx=lx, ly=ly, gravity="none", integrator="sei", dt_sei=h,
                     collision_checks=checks, epsilon=0.5)
    return Simulation(cfg, pos=pos, vel=vel)


@pytest.mark.parametrize("checks", [1, 4])
def test_layers_that_pass_through_in_a_step_are_caught_by_the_checks(checks):
    h = 0.002
    sim = layer_sim(checks, h)
    n = sim.n // 2
    p0 = sim.vel.sum(axis=0)
    n_coll, overlap = sim.step(h)
    upper, lower = sim.pos[:n, 2], sim.pos[n:, 2]
    if checks == 1:
        # the layers met and parted within the step: nothing overlaps at its end, no impact
        # is seen, and the upper layer is now below the lower one
        assert n_coll == 0 and overlap == 0.0
        assert np.all(upper < lower)
    else:
        # each pair is found at the first check, a quarter step in, 1.4 - 0.65 diameters
        # apart (0.25 deep), bounces once, and the layers part with the upper one above
        assert n_coll == n
        assert overlap == pytest.approx(0.25, abs=1e-4)
        assert np.all(upper > lower + D)
        # the normal velocities reversed and halved (epsilon 0.5)
        assert np.allclose(sim.vel[:n, 2], 0.5 * 1.3 * D / h, rtol=1e-4)
        assert np.allclose(sim.vel[n:, 2], -0.5 * 1.3 * D / h, rtol=1e-4)
    # momentum to round-off either way
    assert np.allclose(sim.vel.sum(axis=0), p0, rtol=0, atol=1e-9 * np.abs(sim.vel).sum())


def overlapping_pairs(x, box, t, reach):
    """Every pair closer than reach through its nearest image, by brute force."""
    lx, ly, offset = box.kernel_args(t)[:3]
    i, j = np.triu_indices(len(x), 1)
    dx = x[j, 0] - x[i, 0]
    dy = x[j, 1] - x[i, 1]
    k = -np.rint(dx / lx)
    dx = dx + k * lx
    dy = dy - k * offset
    dy = dy - ly * np.rint(dy / ly)
    dz = x[j, 2] - x[i, 2]
    close = dx * dx + dy * dy + dz * dz < reach * reach
    return set(zip(i[close].tolist(), j[close].tolist(), strict=True))


@pytest.mark.parametrize("seed", range(6))
def test_the_list_holds_every_pair_that_can_overlap_while_it_says_so(seed):
    """A dense sheet searched at t0, then moved (the shear flow, plus peculiar displacements
    up to and past the skin): whenever the list calls itself complete, every pair that
    overlaps now (brute force over all pairs, across the shearing faces) is in it; once the
    moves outrun the skin it says it is not."""
    rng = np.random.default_rng(seed)
    n, lx, ly = 500, 18.0, 22.0
    box = ShearingBox(lx, ly)
    t0 = 3.7 + seed
    x0 = np.column_stack([rng.uniform(-lx / 2, lx / 2, n), rng.uniform(-ly / 2, ly / 2, n),
                          rng.normal(0, 0.3, n)])
    v0 = np.zeros((n, 3))
    v0[:, 1] = -SHEAR * x0[:, 0]
    box.wrap(x0, v0, t0)
    cl = ContactList(box, D)
    x, v = x0.copy(), v0.copy()
    cl.search(x, v, t0)
    listed = set(map(tuple, cl.pairs.tolist()))
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    seen_complete = seen_incomplete = 0
    for scale in np.linspace(0.0, 0.8, 41):
        tau = 0.01 * scale
        moved = x0 + scale * cl.skin * direction * rng.uniform(0, 1, (n, 1))
        moved[:, 1] -= SHEAR * x0[:, 0] * tau
        if cl.complete(moved, t0 + tau):
            seen_complete += 1
            assert overlapping_pairs(moved, box, t0 + tau, D) <= listed
        else:
            seen_incomplete += 1
            assert largest_drift(moved, x0, tau) > 0.45 * cl.skin
    assert seen_complete > 5 and seen_incomplete > 5


def test_a_list_outrun_within_a_step_is_searched_again():
    """Layers closing by 2.6 diameters a step outrun a skin of 0.3 diameters between two of 32
    checks: the step searches more than once, and still finds every pair once."""
    h = 0.002
    sim = layer_sim(32, h)
    searches = []
    search = ContactList.search

    def counted(self, *args):
        searches.append(1)
        return search(self, *args)

    ContactList.search = counted
    try:
        n_coll, _ = sim.step(h)
    finally:
        ContactList.search = search
    assert len(searches) > 1
    assert n_coll == sim.n // 2


def test_the_checks_fall_at_h_over_c():
    """A single pair closing head-on: with c checks it is found at the first check after it
    touches, so the overlap reported is the approach since contact at that check."""
    h = 0.01
    closing = 0.8 * D / h  # 0.8 diameters a step
    pos = np.array([[0.0, 0.0, 0.575 * D], [0.0, 0.0, -0.575 * D]])  # 1.15 D apart
    vel = np.array([[0.0, 0.0, -closing / 2], [0.0, 0.0, closing / 2]])
    for c, expected in ((1, 0.65), (2, 0.25), (4, 0.05), (8, 0.05)):
        cfg = RingConfig(n=2, lx=10.0, ly=10.0, gravity="none", integrator="sei", dt_sei=h,
                         collision_checks=c)
        sim = Simulation(cfg, pos=pos, vel=vel)
        n_coll, overlap = sim.step(h)
        assert n_coll == 1
        # at check q (time q h / c) the pair has closed 0.8 q / c diameters from 1.15 apart
        assert overlap == pytest.approx(expected, abs=2e-4), c


@pytest.mark.parametrize("bad", [0, 65, 2.5, True, "4"])
def test_collision_checks_is_validated(bad):
    with pytest.raises(ConfigError, match="collision_checks"):
        RingConfig(collision_checks=bad)


def test_a_file_from_before_the_checks_resumes_with_one_a_step(tmp_path):
    """A run file whose config has no collision_checks was run with one check a step: it is
    read (and resumed) as such, not with today's default."""
    import json

    import h5py

    cfg = RingConfig(n=60, lx=20.0, ly=20.0, integrator="sei", collision_checks=1,
                     checkpoint_every=0.01, snapshot_every=0.01)
    path = tmp_path / "old.h5"
    Simulation(cfg).run(orbits=0.01, output=path)
    with h5py.File(path, "r+") as f:
        stored = json.loads(f.attrs["config"])
        del stored["collision_checks"]
        f.attrs["config"] = json.dumps(stored)
    assert open_run(path).ring_config().collision_checks == 1
    sim = Simulation.resume(path)
    assert sim.config.collision_checks == 1 and sim.integrator.collision_checks == 1
    sim.run(orbits=0.02)
    assert open_run(path).config["collision_checks"] == 1


@pytest.mark.parametrize("sized", [False, True])
def test_resolving_the_listed_pairs_is_resolving_those_found(sized):
    """Where no particle has two others near (so the order of the pairs does not matter), the
    candidates of a wider search resolve to the very bits of a new search: the same impacts,
    positions, velocities, deepest overlap and tallies."""
    from ringbox.core.collision_laws import make_law
    from ringbox.core.kernels.collisions import (
        N_TALLY,
        resolve_collisions,
        resolve_collisions_sized,
        resolve_listed,
    )

    rng = np.random.default_rng(11)
    n, lx, ly, t = 700, 40.0, 40.0, 2.3
    box = ShearingBox(lx, ly)
    x = np.column_stack([rng.uniform(-lx / 2, lx / 2, n), rng.uniform(-ly / 2, ly / 2, n),
                         rng.normal(0, 0.2, n)])
    v = rng.normal(0, 1.0, (n, 3))
    v[:, 1] -= SHEAR * x[:, 0]
    box.wrap(x, v, t)
    radius = rng.uniform(0.35, R_P, n) if sized else None
    mass = 1.5 * (radius / R_P) ** 3 if sized else None
    size = radius if sized else D
    reach = 2 * radius.max() if sized else D
    # keep the particles with at most one neighbour within the wider reach
    near, _ = find_pairs(x, *box.kernel_args(t), 1.3 * reach)
    keep = np.bincount(near.ravel(), minlength=n) <= 1
    x, v = x[keep], v[keep]
    if sized:
        radius, mass, size = radius[keep], mass[keep], radius[keep]
    law = make_law(RingConfig(restitution="bridges", restitution_vc=0.3)).kernel_args()
    tallies = np.zeros(N_TALLY), np.zeros(N_TALLY)
    a_x, a_v, b_x, b_v = x.copy(), v.copy(), x.copy(), v.copy()
    if sized:
        a = resolve_collisions_sized(a_x, a_v, *box.kernel_args(t), radius, mass, law, 1,
                                     tallies[0])
    else:
        a = resolve_collisions(a_x, a_v, *box.kernel_args(t), D, law, 1, tallies[0])
    listed, _ = find_pairs(b_x, *box.kernel_args(t), 1.3 * reach)
    b = resolve_listed(b_x, b_v, *box.kernel_args(t), listed, size, mass, law, 1, tallies[1])
    assert a[0] == b[0] > 3 and a[1] == b[1] > 0
    assert np.array_equal(a_x, b_x) and np.array_equal(a_v, b_v)
    assert np.array_equal(tallies[0], tallies[1])
