"""The core's contracts: every registered integrator, gravity solver and collision law is held
to the same tests, so a new entry is tested the moment it is registered; the state object
round-trips through the checkpoint; a run file rebuilds a simulation from any snapshot; the
registries stay importable without numba; no name branch outside them."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import buildable

from ringbox import RingConfig, Simulation
from ringbox.core.box import ShearingBox
from ringbox.core.collision_laws import COLLISION_LAWS, ConstantRestitution
from ringbox.core.config import ConfigError
from ringbox.core.gravity import GRAVITY_SOLVERS
from ringbox.core.integrators import INTEGRATORS
from ringbox.core.state import State

SRC = Path(__file__).resolve().parents[1] / "src" / "ringbox"
# each solver's documented force accuracy against the float64 direct sum (median relative
# error; docs/validation/accuracy.md, docs/performance/tree_accuracy.md): a new solver adds
# its own line here
SOLVER_MEDIAN_ERROR = {"direct": 1e-12, "direct32": 1e-5, "tree": 1e-2, "tree32": 1e-2,
                       "none": None, "gpu": 1e-12, "gpu32": 1e-5,
                       # not an approximation but the paper's other window (median 0.13 here,
                       # pairs over a third of a box apart); its own sum: tests/test_subregion.py
                       "subregion": 0.3, "subregion32": 0.3}


def _state(n=400, seed=5, lx=30.0, ly=34.0):
    rng = np.random.default_rng(seed)
    pos = np.column_stack([rng.uniform(-lx / 2, lx / 2, n), rng.uniform(-ly / 2, ly / 2, n),
                           rng.normal(0.0, 0.5, n)])
    vel = rng.normal(0.0, 1.0, (n, 3))
    vel[:, 1] -= 1.5 * pos[:, 0]
    return pos, vel, lx, ly


@pytest.mark.parametrize("name", sorted(GRAVITY_SOLVERS))
def test_every_solver_matches_the_direct_sum(name):
    cls = GRAVITY_SOLVERS[name]
    assert name in SOLVER_MEDIAN_ERROR, f"register {name}'s accuracy in this test"
    buildable(cls)
    pos, vel, lx, ly = _state()
    cfg = RingConfig(n=len(pos), lx=lx, ly=ly, gravity=cls.gravity,
                     gravity_precision=cls.precision,
                     integrator="hermite" if cls.jerk_in_precision else "sei")
    box = ShearingBox(lx, ly)
    t = 2.3  # a nonzero shear offset
    ref = GRAVITY_SOLVERS["direct"](cfg, box).acc_jerk(pos, vel, t)[0]
    solver = cls(cfg, box)
    acc = solver.acc(pos, vel, t)
    if not cls.active:
        assert acc is None and not np.any(solver.acc_jerk(pos, vel, t)[0])
        return
    err = np.linalg.norm(acc - ref, axis=1) / np.linalg.norm(ref, axis=1)
    assert np.median(err) < SOLVER_MEDIAN_ERROR[name]


@pytest.mark.parametrize("name", sorted(GRAVITY_SOLVERS))
def test_every_solvers_update_equals_a_fresh_evaluation(name):
    """After collisions moved a few particles, ``update`` gives the field at the new state."""
    cls = buildable(GRAVITY_SOLVERS[name])
    pos, vel, lx, ly = _state(n=300)
    cfg = RingConfig(n=len(pos), lx=lx, ly=ly, gravity=cls.gravity,
                     gravity_precision=cls.precision, integrator="sei", tree_theta=0.0)
    solver = cls(cfg, ShearingBox(lx, ly))
    t = 1.1
    g, jg = solver.acc_jerk(pos, vel, t)
    changed = np.array([3, 17, 250], dtype=np.int64)
    old_pos, old_vel = pos[changed].copy(), vel[changed].copy()
    pos, vel = pos.copy(), vel.copy()
    pos[changed] += 0.05
    vel[changed] *= -0.5
    g1, jg1 = solver.update(pos, vel, old_pos, old_vel, changed, t, g, jg)
    fresh_g, fresh_jg = solver.acc_jerk(pos, vel, t)
    np.testing.assert_allclose(g1, fresh_g, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(jg1, fresh_jg, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name", sorted(INTEGRATORS))
def test_every_integrator_keeps_a_free_epicycle(name):
    """Without gravity or collisions a particle's guiding centre b = 4 x + 2 vy and epicycle
    amplitude are constants of Hill's equations: every integrator keeps them over an orbit."""
    pos = np.array([[0.3, 0.0, 0.2]])
    vel = np.array([[0.4, -1.5 * 0.3 + 0.1, 0.0]])
    cfg = RingConfig(n=1, lx=40.0, ly=40.0, gravity="none", collisions=False,
                     integrator=name, dt_max=0.01, dt_sei=0.01)
    sim = Simulation(cfg, pos=pos, vel=vel)

    def invariants(s):
        x, vx, vy = s.pos[0, 0], s.vel[0, 0], s.vel[0, 1]
        b = 4 * x + 2 * vy
        return b, np.hypot(x - b, vx), np.hypot(s.pos[0, 2], s.vel[0, 2])

    before = invariants(sim)
    for _ in range(628):
        sim.step(sim.timestep())
    np.testing.assert_allclose(invariants(sim), before, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("name", sorted(COLLISION_LAWS))
def test_every_collision_law_packs_for_the_kernel(name):
    law = COLLISION_LAWS[name].from_config(RingConfig(epsilon=0.3, restitution=name,
                                                      restitution_vc=1.0))
    args = law.kernel_args()
    assert args.dtype == np.float64 and args[0] == law.code


def test_constant_law_is_the_configs_epsilon_and_an_unknown_code_is_refused():
    from ringbox.core.kernels.collisions import resolve_collisions

    assert ConstantRestitution.from_config(RingConfig(epsilon=0.3)).epsilon == 0.3
    pos = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    vel = np.array([[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0]])
    with pytest.raises(ValueError, match="unknown restitution law"):
        resolve_collisions(pos, vel, 20.0, 20.0, 0.0, 0.6, np.array([99.0, 0.5]), 1)


def test_config_names_come_from_the_registries():
    with pytest.raises(ConfigError, match="integrator must be one of hermite, sei"):
        RingConfig(integrator="leapfrog")
    with pytest.raises(ConfigError, match="restitution must be one of constant"):
        RingConfig(restitution="hertz")


def test_state_round_trips_through_the_checkpoint(tmp_path):
    sim = Simulation(RingConfig(n=80, tau=0.3, seed=2))
    for _ in range(3):
        sim.step(sim.timestep())
    ck = sim.checkpoint()
    back = State.from_checkpoint(ck)
    assert back.to_checkpoint().keys() == ck.keys()
    for key, value in back.to_checkpoint().items():
        # t_last_sample is NaN before the first sample (no interval yet)
        assert np.array_equal(value, ck[key], equal_nan=isinstance(value, float)), key
    with pytest.raises(ConfigError, match="lacks pos"):
        State.from_checkpoint({k: v for k, v in ck.items() if k != "pos"})
    with pytest.raises(ConfigError, match="wrong shape"):
        State.from_checkpoint(dict(ck, vel=ck["vel"][:-1]))
    with pytest.raises(ConfigError, match="holds 80 particles"):
        Simulation.from_state(sim.config.replace(n=40), back)
    again = Simulation.from_state(sim.config, back)
    again.step(0.01)
    sim.step(0.01)
    assert np.array_equal(again.pos, sim.pos)  # the state is all a step needs


def test_run_file_rebuilds_a_simulation_from_any_snapshot(tmp_path):
    cfg = RingConfig(n=120, tau=0.3, seed=4, integrator="sei")
    run = Simulation(cfg).run(orbits=0.2, output=tmp_path / "a.h5", snapshot_every=0.1)
    assert run.ring_config() == cfg.replace(orbits=0.2, snapshot_every=0.1)
    snap = run.snapshot(1)
    sim = run.simulation(1)
    assert sim.t == snap.t and np.array_equal(sim.pos, snap.pos)
    assert np.array_equal(sim.ids, snap.id)
    # from the snapshot at 0.1 orbit, SEI repeats the original run's second half bit for bit
    # (SEI carries nothing but the state, which the snapshot holds whole)
    again = sim.run(orbits=0.2, output=tmp_path / "b.h5")
    assert np.array_equal(again.snapshot(-1).pos, run.snapshot(-1).pos)


def test_registries_and_config_import_without_numba():
    code = ("import sys; import ringbox.core.config, ringbox.core.gravity, "
            "ringbox.core.integrators, ringbox.core.collision_laws, ringbox.cli; "
            "print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_no_name_branches_outside_the_registries():
    """Behaviour that depends on the integrator or the solver lives in its class: no
    ``integrator == ...``, ``gravity == ...`` or table keyed by their names anywhere else in
    the core."""
    names = "|".join(sorted({*INTEGRATORS, *GRAVITY_SOLVERS}, key=len, reverse=True))
    # comparisons with a name, and tables keyed by one ({"sei": ..., "hermite": ...})
    pattern = re.compile(rf"\b(integrator|gravity)\s*(==|!=)\s*[\"']|[\"']({names})[\"']\s*:")
    core = [p for p in SRC.rglob("*.py")
            if not {"gravity", "integrators"} & set(p.relative_to(SRC).parts[:-1])]
    hits = [f"{p.relative_to(SRC)}:{i}" for p in core
            for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert not hits, hits
