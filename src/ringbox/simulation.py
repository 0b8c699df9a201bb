"""The simulation loop: step control, sampling, snapshots, checkpoints, progress.

One ``Simulation`` holds the state (positions, full rotating-frame velocities, the self-gravity
and its jerk at that state, the time) and advances it with the chosen integrator. Everything that
happens on a cadence (timeseries samples, snapshots, checkpoints, the end) happens at an exact
time: the step before it is shortened to land on it, so a run killed and resumed from a
checkpoint takes the very same steps as one that never stopped.

Step size (Eq. 10 and two bounds, all named in RingConfig):
    h = min( alpha min_i |a_i|/|da_i/dt|,  dt_max,  eta_coll 2 r_p / (2 max_i |u_i|) )
with a the full acceleration of Eq. (2) and u the peculiar velocity. The last bound keeps the
approach of any pair in one step below eta_coll of a diameter (2 max |u| bounds every relative
speed), hence overlaps shallow.

Collisions change velocities (and overlap removal positions) after the corrector, so the
gravity and jerk computed at the predicted state are stale for the particles involved (the jerk
above all: it depends on relative velocities, which a collision reverses). ``gravity_delta``
brings them up to date: rows of the changed particles are recomputed at the post-collision
state, every other row swaps the old pair term of each changed particle for the new one (cost
O(N k) for k changed particles, against O(N^2) for a fresh evaluation). What remains is the
scheme's own O(h^4) difference between the predicted and the corrected state, as in any
Hermite code. The Hill terms are recomputed from the state whenever they are needed, so they
are never stale.

integrator="sei" (integrators/sei.py) takes the fixed step ``dt_sei`` instead (shortened only to
land on cadence times, by the same rule), evaluates the self-gravity once per step at the
drifted mid-step positions, and carries no derivatives from one step to the next, so collisions
leave nothing stale. ``g`` then holds the last kick's gravity (for inspection) and ``jg`` zeros.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numba
import numpy as np

from . import units
from .box import ShearingBox, peculiar
from .config import ConfigError, RingConfig
from .initial import initial_conditions
from .integrators.hermite import hermite_step
from .integrators.sei import sei_step
from .kernels.collisions import resolve_collisions
from .kernels.gravity import gravity_delta, gravity_direct, gravity_direct_acc, gravity_direct_acc32
from .kernels.hill import total_acc, total_jerk
from .kernels.tree import gravity_tree
from .runfile import RunWriter, default_output_path, open_run

# Above this fraction of particles changed by collisions in one step, a fresh O(N^2) sum is
# cheaper than the O(N k) update (measured at N = 2460: the update costs 0.31 of a fresh sum
# at k/N = 0.12, 0.57 at 0.24, 0.76 at 0.37; benchmarks/bench_delta.py).
DELTA_MAX_FRACTION = 0.5
# With gravity="tree" the update (the changed rows recomputed in full, the others corrected by
# exact pair terms: consistent with the tree's field to its own error) wins below this many
# changed particles, whatever N: measured crossing at k = 1500 (N 21290) and 1640 (N 1e5) with
# the group-walk tree (benchmarks/tree_delta.py; docs/performance/tree_accuracy.md).
TREE_DELTA_MAX_CHANGED = 1500


class Simulation:
    """A shearing-box ring simulation (see DESIGN.md section 3 for the interface).

    ``Simulation(cfg)`` draws initial conditions from ``cfg.seed``; ``Simulation(cfg, pos=...,
    vel=...)`` starts from given particles (full velocities, shear included), and n is then
    their number.
    """

    def __init__(self, config: RingConfig, pos=None, vel=None):
        if (pos is None) != (vel is None):
            raise ConfigError("Give both pos and vel, or neither.")
        rng_state = None
        if pos is not None:
            pos = np.array(pos, dtype=np.float64, order="C")
            vel = np.array(vel, dtype=np.float64, order="C")
            if pos.ndim != 2 or pos.shape[1] != 3 or vel.shape != pos.shape or len(pos) == 0:
                raise ConfigError(f"pos and vel must be (N, 3) arrays of the same shape; got "
                                  f"{pos.shape} and {vel.shape}.")
            if not (np.isfinite(pos).all() and np.isfinite(vel).all()):
                raise ConfigError("pos and vel must be finite.")
            if config.n != len(pos):
                config = config.replace(n=len(pos))
        self.config = config
        self.box = ShearingBox(config.lx, config.ly)
        if pos is None:
            pos, vel, rng = initial_conditions(config)
            rng_state = json.dumps(rng.bit_generator.state)
        self.rng_state = rng_state
        self.t = 0.0
        self.n_steps = 0
        self.box.wrap(pos, vel, 0.0)
        self.pos, self.vel = pos, vel
        self.ids = np.arange(len(pos), dtype=np.int64)
        self.g, self.jg = self._gravity(pos, vel, 0.0)
        # cadence bookkeeping: indices of the next event of each kind
        self._i_sample = self._i_snapshot = self._i_checkpoint = 0
        self._coll_since_sample = 0
        self._overlap_since_sample = 0.0
        self._last_dt = 0.0
        self.writer: RunWriter | None = None

    # --- physics ----------------------------------------------------------------------------

    @property
    def n(self) -> int:
        return len(self.pos)

    def _gravity(self, pos, vel, t):
        g = np.zeros_like(pos)
        jg = np.zeros_like(pos)
        if self.config.gravity == "direct":
            gravity_direct(pos, vel, self.box.lx, self.box.ly, self.box.offset(t), units.G *
                           units.MASS, g, jg)
        elif self.config.gravity == "tree":
            gravity_tree(pos, vel, self.box.lx, self.box.ly, self.box.offset(t), units.G *
                         units.MASS, g, jg, self.config.tree_theta)
        return g, jg

    def _update_is_cheaper(self, k: int, n: int) -> bool:
        """Whether the O(N k) update after collisions beats a fresh evaluation. It costs
        about 3 N k pair terms: against a direct sum (N^2) that is a fraction of N, against a
        tree (about N times a cost per particle that grows only like log N) a number of
        changed particles."""
        if k > DELTA_MAX_FRACTION * n:
            return False
        return self.config.gravity != "tree" or k <= TREE_DELTA_MAX_CHANGED

    def _kick_gravity(self, t):
        """The SEI kick's gravity: x, v -> self-gravity acceleration at time t (None without
        gravity). Direct summation uses the acceleration-only kernel (1.1-1.2x faster than
        acc + jerk at N = 1600-5052, one thread; benchmarks/bench_sei.py); any other gravity
        goes through ``_gravity``."""
        cfg = self.config
        if cfg.gravity == "none":
            return None
        if cfg.gravity == "direct":
            lx, ly, offset = self.box.lx, self.box.ly, self.box.offset(t)
            kernel = (gravity_direct_acc32 if cfg.gravity_precision == "float32"
                      else gravity_direct_acc)

            def acc(x, v):
                g = np.empty_like(x)
                kernel(x, lx, ly, offset, units.G * units.MASS, g)
                return g

            return acc
        return lambda x, v: self._gravity(x, v, t)[0]

    def derivatives(self):
        """Full acceleration and jerk of Eq. (2) at the current state."""
        a = total_acc(self.pos, self.vel, self.g)
        return a, total_jerk(self.vel, a, self.jg)

    def timestep(self, acc=None, jerk=None) -> float:
        """The step of Eq. (10), capped by dt_max and by the collision bound (Hermite); the
        fixed dt_sei (SEI)."""
        cfg = self.config
        if cfg.integrator == "sei":
            return cfg.dt_sei
        if acc is None:
            acc, jerk = self.derivatives()
        amag = np.sqrt(np.einsum("ij,ij->i", acc, acc))
        jmag = np.sqrt(np.einsum("ij,ij->i", jerk, jerk))
        moving = jmag > 0.0
        h = cfg.dt_max
        if moving.any():
            h = min(h, cfg.alpha * float(np.min(amag[moving] / jmag[moving])))
        if cfg.collisions:
            u = peculiar(self.pos, self.vel)
            umax = float(np.sqrt(np.max(np.einsum("ij,ij->i", u, u))))
            if umax > 0.0:
                h = min(h, cfg.eta_coll * 2.0 * cfg.r_p / (2.0 * umax))
        return h

    def step(self, h: float, acc=None, jerk=None) -> tuple[int, float]:
        """Advance by h: Hermite (or SEI) step, boundaries, collisions. Returns (collisions,
        overlap). acc, jerk (Hermite only): the derivatives at the current state, if known."""
        cfg = self.config
        if cfg.integrator == "sei":
            return self._step_sei(h)
        if acc is None:
            acc, jerk = self.derivatives()
        t1 = self.t + h
        x1, v1, g1, jg1 = hermite_step(self.pos, self.vel, acc, jerk, h,
                                       lambda xp, vp: self._gravity(xp, vp, t1))
        n_coll, overlap, changed, old_pos, old_vel = self._boundaries_and_collisions(x1, v1, t1)
        if len(changed) and cfg.gravity != "none":
            if self._update_is_cheaper(len(changed), len(x1)):
                gravity_delta(x1, v1, old_pos, old_vel, changed, self.box.lx, self.box.ly,
                              self.box.offset(t1), units.G * units.MASS, g1, jg1)
            else:
                g1, jg1 = self._gravity(x1, v1, t1)
        self.pos, self.vel, self.g, self.jg = x1, v1, g1, jg1
        self.t = t1
        self.n_steps += 1
        self._last_dt = h
        return n_coll, overlap

    def _boundaries_and_collisions(self, x1, v1, t1):
        """Wrap the stepped state at t1, then resolve collisions in place (every integrator
        does the same); returns resolve_collisions' (n, overlap, changed, old_pos, old_vel)."""
        cfg = self.config
        self.box.wrap(x1, v1, t1)
        if not cfg.collisions:
            return 0, 0.0, np.empty(0, dtype=np.int64), None, None
        out = resolve_collisions(x1, v1, self.box.lx, self.box.ly, self.box.offset(t1),
                                 2.0 * cfg.r_p, cfg.epsilon, cfg.collision_sweeps)
        if len(out[2]):
            self.box.wrap(x1, v1, t1)  # overlap removal can push a particle across a face
        return out

    def _step_sei(self, h: float) -> tuple[int, float]:
        t1 = self.t + h
        x1, v1, g1 = sei_step(self.pos, self.vel, h, self._kick_gravity(self.t + 0.5 * h))
        n_coll, overlap, _, _, _ = self._boundaries_and_collisions(x1, v1, t1)
        self.pos, self.vel = x1, v1
        self.g = g1 if g1 is not None else np.zeros_like(x1)
        self.jg = np.zeros_like(x1)
        self.t = t1
        self.n_steps += 1
        self._last_dt = h
        return n_coll, overlap

    # --- measurements -----------------------------------------------------------------------

    def sample(self) -> dict:
        """One timeseries row: rms peculiar velocities and the step statistics since the last
        (dt is the step the criteria chose, before landing on a cadence time shortened it)."""
        u = peculiar(self.pos, self.vel)
        rms = np.sqrt(np.mean(u * u, axis=0))
        return {"t": self.t, "vx_rms": float(rms[0]), "vy_rms": float(rms[1]),
                "vz_rms": float(rms[2]), "dt": self._last_dt,
                "n_collisions": int(self._coll_since_sample),
                "max_overlap": float(self._overlap_since_sample), "n_steps": int(self.n_steps)}

    # --- checkpoints ------------------------------------------------------------------------

    def checkpoint(self) -> dict:
        """Everything needed to continue bit for bit."""
        return {"pos": self.pos, "vel": self.vel, "g": self.g, "jg": self.jg, "id": self.ids,
                "t": float(self.t), "n_steps": int(self.n_steps),
                "i_sample": self._i_sample, "i_snapshot": self._i_snapshot,
                "i_checkpoint": self._i_checkpoint,
                "coll_since_sample": int(self._coll_since_sample),
                "overlap_since_sample": float(self._overlap_since_sample),
                "last_dt": float(self._last_dt),
                "rng_state": self.rng_state or ""}

    @classmethod
    def resume(cls, path) -> Simulation:
        """A simulation restored from the checkpoint of a run file, ready to ``run`` on."""
        run = open_run(path)
        ck = run.checkpoint
        if not ck:
            raise ConfigError(f"{path} holds no checkpoint to resume from.")
        cfg = RingConfig.from_dict(run.config)
        sim = cls.__new__(cls)
        sim.config = cfg
        sim.box = ShearingBox(cfg.lx, cfg.ly)
        sim.pos = np.ascontiguousarray(ck["pos"])
        sim.vel = np.ascontiguousarray(ck["vel"])
        sim.g = np.ascontiguousarray(ck["g"])
        sim.jg = np.ascontiguousarray(ck["jg"])
        sim.ids = np.asarray(ck["id"])
        sim.t = float(ck["t"])
        sim.n_steps = int(ck["n_steps"])
        sim._i_sample = int(ck["i_sample"])
        sim._i_snapshot = int(ck["i_snapshot"])
        sim._i_checkpoint = int(ck["i_checkpoint"])
        sim._coll_since_sample = int(ck["coll_since_sample"])
        sim._overlap_since_sample = float(ck["overlap_since_sample"])
        sim._last_dt = float(ck["last_dt"])
        sim.rng_state = ck.get("rng_state") or None
        sim.writer = RunWriter.reopen(path)
        sim.writer.drop_after(sim.t)
        return sim

    # --- the loop ---------------------------------------------------------------------------

    def run(self, orbits: float | None = None, output=None, *, snapshot_every=None,
            checkpoint_every=None, sample_every=None, force: bool = False, progress=False):
        """Run until ``orbits`` in all (default: the config's), writing the run file.

        Cadences are in orbits and default to the config's. Returns the open run (``Run``).
        """
        changes = {k: v for k, v in (("orbits", orbits), ("snapshot_every", snapshot_every),
                                     ("checkpoint_every", checkpoint_every),
                                     ("sample_every", sample_every)) if v is not None}
        if changes:
            self.config = self.config.replace(**changes)
        cfg = self.config
        t_end = _on_cadence(cfg.orbits * units.T_ORBIT,
                            (cfg.sample_every, cfg.snapshot_every, cfg.checkpoint_every))
        if self.writer is None:
            path = Path(output) if output is not None else default_output_path()
            self.writer = RunWriter.create(path, cfg.to_dict(), force=force,
                                           extra_attrs={"threads": numba.get_num_threads()})
            self._record_events(force_snapshot=True)
        else:
            self.writer.set_config(cfg.to_dict())
        bar = _Progress(self, t_end) if progress else None
        try:
            while self.t < t_end - _slack(t_end):
                t_next = min(_event_time(self._i_sample, cfg.sample_every),
                             _event_time(self._i_snapshot, cfg.snapshot_every),
                             _event_time(self._i_checkpoint, cfg.checkpoint_every), t_end)
                acc = jerk = None
                if cfg.integrator == "hermite":
                    acc, jerk = self.derivatives()
                h = h_crit = self.timestep(acc, jerk)
                remaining = t_next - self.t
                landing = h >= remaining - _slack(self.t)
                if landing:
                    h = remaining
                elif h > 0.5 * remaining:
                    h = 0.5 * remaining  # two even steps rather than a long and a sliver
                n_coll, overlap = self.step(h, acc, jerk)
                self._last_dt = h_crit
                if landing:
                    self.t = t_next
                self._coll_since_sample += n_coll
                self._overlap_since_sample = max(self._overlap_since_sample, overlap)
                if landing:
                    self._record_events(final=self.t >= t_end - _slack(t_end))
                    if bar is not None:
                        bar.update()
        finally:
            if bar is not None:
                bar.close()
        return open_run(self.writer.path)

    def _record_events(self, force_snapshot: bool = False, final: bool = False) -> None:
        cfg = self.config
        t = self.t
        due = lambda i, every: t >= _event_time(i, every) - _slack(t)  # noqa: E731
        if due(self._i_sample, cfg.sample_every):
            self.writer.append_sample(self.sample())
            self._coll_since_sample = 0
            self._overlap_since_sample = 0.0
            self._i_sample = _next_index(t, cfg.sample_every)
        snap_due = due(self._i_snapshot, cfg.snapshot_every)
        if snap_due or force_snapshot or final:
            self.writer.add_snapshot(t, self.pos, self.vel, self.ids)
            if snap_due:
                self._i_snapshot = _next_index(t, cfg.snapshot_every)
        ck_due = due(self._i_checkpoint, cfg.checkpoint_every)
        if ck_due:
            self._i_checkpoint = _next_index(t, cfg.checkpoint_every)
        if ck_due or force_snapshot or final:
            self.writer.commit(self.checkpoint())


def _event_time(i: int, every_orbits: float) -> float:
    """The i-th time of a cadence; the one formula every comparison uses, so landing is exact."""
    return i * (every_orbits * units.T_ORBIT)


def _slack(t: float) -> float:
    """Cadence times this close to t count as reached: 40 orbits and the 2500th sample at
    0.016 orbits are the same moment, though their floats differ in the last bit."""
    return 1e-9 * max(1.0, abs(t))


def _on_cadence(t: float, cadences) -> float:
    """The earliest cadence time within the slack of t, else t: the very float a longer run
    lands on there, so that a run stopped at t and resumed repeats the longer one bit for bit."""
    near = [_event_time(round(t / (every * units.T_ORBIT)), every) for every in cadences]
    return min((x for x in near if abs(x - t) <= _slack(t)), default=t)


def _next_index(t: float, every_orbits: float) -> int:
    """Index of the first cadence time after t (beyond the slack)."""
    i = int(math.floor(t / (every_orbits * units.T_ORBIT))) + 1
    while _event_time(i, every_orbits) <= t + _slack(t):
        i += 1
    while _event_time(i - 1, every_orbits) > t + _slack(t):
        i -= 1
    return i


class _Progress:
    """A rich progress bar with simulated time and speed (to stderr)."""

    def __init__(self, sim: Simulation, t_end: float):
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

        self.sim = sim
        self.t_end = t_end
        self.wall0 = time.perf_counter()
        self.steps0 = sim.n_steps
        self.t0 = sim.t
        self.progress = Progress(
            TextColumn("[bold]ringbox[/]"), BarColumn(),
            TextColumn("t = {task.fields[t]:.2f} / {task.fields[end]:.2f} orbits"),
            TextColumn("{task.fields[speed]}"), TimeRemainingColumn(), transient=False,
            console=Console(stderr=True))
        self.progress.start()
        self.task = self.progress.add_task("run", total=t_end, completed=sim.t,
                                           t=sim.t / units.T_ORBIT, end=t_end / units.T_ORBIT,
                                           speed="")
        self._last = 0.0

    def update(self):
        now = time.perf_counter()
        if now - self._last < 0.2 and self.sim.t < self.t_end:
            return
        self._last = now
        wall = max(now - self.wall0, 1e-9)
        steps = self.sim.n_steps - self.steps0
        orbits_per_min = (self.sim.t - self.t0) / units.T_ORBIT / wall * 60.0
        speed = (f"{steps * self.sim.n / wall:.3g} particle-steps/s, "
                 f"{orbits_per_min:.2f} orbits/min")
        self.progress.update(self.task, completed=self.sim.t, t=self.sim.t / units.T_ORBIT,
                             speed=speed)

    def close(self):
        self.update()
        self.progress.stop()
