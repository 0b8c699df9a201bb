"""The simulation loop: cadences, boundaries, collisions, the run file, progress.

A ``Simulation`` holds a ``State`` (state.py) and three parts chosen by name from their
registries: the integrator (integrators/), the self-gravity solver bound to the box
(gravity/) and the collision law (collision_laws.py). It knows nothing of how any of them
works. One step::

    prep = integrator.prepare(state); h = integrator.timestep(state, prep)
    x1, v1, g1, jg1 = integrator.advance(state, h, prep)     # asks the solver for gravity
    box.wrap(x1, v1, t1); resolve_collisions(x1, v1, ..., law)  # the loop's own work
    g1, jg1 = integrator.after_collisions(...)                # e.g. Hermite's gravity update

Everything that happens on a cadence (timeseries samples, snapshots, checkpoints, the end)
happens at an exact time: the step before it is shortened to land on it, so a run killed and
resumed from a checkpoint takes the very same steps as one that never stopped (cadence.py).
Time spent is charged to categories (timers.py), read by ``ringbox bench``.
"""

from __future__ import annotations

import json

import numba
import numpy as np

from . import cadence, units
from .box import ShearingBox, peculiar
from .collision_laws import make_law
from .config import ConfigError, RingConfig
from .gravity import make_gravity
from .initial import initial_conditions
from .integrators import make_integrator
from .kernels.collisions import resolve_collisions
from .kernels.hill import derivatives
from .progress import RunProgress
from .runfile import RunWriter, default_output_path, open_run
from .state import State
from .timers import Timers

_NONE_CHANGED = np.empty(0, dtype=np.int64)


class Simulation:
    """A shearing-box ring simulation (docs/design.md: the architecture).

    ``Simulation(cfg)`` draws initial conditions from ``cfg.seed``; ``Simulation(cfg, pos=...,
    vel=...)`` starts from given particles (full velocities, shear included), and n is then
    their number; ``t`` is the start time (the shearing images' offset depends on it).
    """

    def __init__(self, config: RingConfig, pos=None, vel=None, *, t: float = 0.0):
        if (pos is None) != (vel is None):
            raise ConfigError("Give both pos and vel, or neither.")
        rng_state = None
        if pos is not None:
            pos, vel = _particles(pos, vel)
            if config.n != len(pos):
                config = config.replace(n=len(pos))
        else:
            pos, vel, rng = initial_conditions(config)
            rng_state = json.dumps(rng.bit_generator.state)
        t = float(t)
        if not np.isfinite(t):
            raise ConfigError(f"t must be finite, got {t!r}.")
        self.timers = Timers()
        self._bind(config)
        self.box.wrap(pos, vel, t)
        g, jg = self.gravity.acc_jerk(pos, vel, t)
        self.state = State(pos, vel, g, jg, ids=np.arange(len(pos), dtype=np.int64), t=t,
                           rng_state=rng_state)
        self.writer: RunWriter | None = None

    def _bind(self, config: RingConfig) -> None:
        """Choose the parts by name for this config; the box is bound to the solver once."""
        self.config = config
        self.box = ShearingBox(config.lx, config.ly)
        self.gravity = make_gravity(config, self.box)
        self.integrator = make_integrator(config, self.gravity, self.timers)
        self.law = make_law(config)
        self._law_args = self.law.kernel_args()

    @classmethod
    def from_state(cls, config: RingConfig, state: State) -> Simulation:
        """A simulation that continues ``state`` exactly (its carried forces included)."""
        if state.n != config.n:
            raise ConfigError(f"The state holds {state.n} particles, the config n = {config.n}.")
        sim = cls.__new__(cls)
        sim.timers = Timers()
        sim._bind(config)
        sim.state = state
        sim.writer = None
        return sim

    # --- the state, by name -----------------------------------------------------------------

    pos = property(lambda self: self.state.pos)
    vel = property(lambda self: self.state.vel)
    g = property(lambda self: self.state.g)
    jg = property(lambda self: self.state.jg)
    ids = property(lambda self: self.state.ids)
    t = property(lambda self: self.state.t)
    n_steps = property(lambda self: self.state.n_steps)
    rng_state = property(lambda self: self.state.rng_state)

    @property
    def n(self) -> int:
        return self.state.n

    # --- one step ---------------------------------------------------------------------------

    def derivatives(self):
        """Full acceleration and jerk of Eq. (2) at the current state."""
        s = self.state
        return derivatives(s.pos, s.vel, s.g, s.jg)

    def prepare(self):
        """The integrator's work shared by ``timestep`` and ``step`` at the current state."""
        with self.timers("integrator"):
            return self.integrator.prepare(self.state)

    def timestep(self, prep=None) -> float:
        """The integrator's step at the current state (Hermite: Eq. 10 and its caps; SEI: the
        fixed dt_sei). ``prep``: ``prepare()``'s result, if already known."""
        if prep is None:
            prep = self.prepare()
        with self.timers("integrator"):
            return self.integrator.timestep(self.state, prep)

    def step(self, h: float, prep=None) -> tuple[int, float]:
        """Advance by h: the integrator's step, boundaries, collisions. Returns (collisions,
        deepest overlap)."""
        s = self.state
        if prep is None:
            prep = self.prepare()
        t1 = s.t + h
        x1, v1, g1, jg1 = self.integrator.advance(s, h, prep)
        n_coll, overlap, changed, old_pos, old_vel = self._boundaries_and_collisions(x1, v1, t1)
        g1, jg1 = self.integrator.after_collisions(x1, v1, t1, g1, jg1, changed, old_pos,
                                                   old_vel)
        s.pos, s.vel, s.g, s.jg, s.t = x1, v1, g1, jg1, t1
        s.n_steps += 1
        s.last_dt = h
        return n_coll, overlap

    def _boundaries_and_collisions(self, x1, v1, t1):
        """Wrap the stepped state at t1, then resolve collisions in place; returns
        resolve_collisions' (n, overlap, changed, old_pos, old_vel)."""
        cfg = self.config
        with self.timers("boundaries"):
            self.box.wrap(x1, v1, t1)
        if not cfg.collisions:
            return 0, 0.0, _NONE_CHANGED, None, None
        with self.timers("collisions"):
            out = resolve_collisions(x1, v1, *self.box.kernel_args(t1), 2.0 * cfg.r_p,
                                     self._law_args, cfg.collision_sweeps)
        if len(out[2]):
            with self.timers("boundaries"):
                self.box.wrap(x1, v1, t1)  # overlap removal can push a particle across a face
        return out

    # --- measurements -----------------------------------------------------------------------

    def sample(self) -> dict:
        """One timeseries row: rms peculiar velocities and the step statistics since the last
        (dt is the step the criteria chose, before landing on a cadence time shortened it)."""
        s = self.state
        u = peculiar(s.pos, s.vel)
        rms = np.sqrt(np.mean(u * u, axis=0))
        return {"t": s.t, "vx_rms": float(rms[0]), "vy_rms": float(rms[1]),
                "vz_rms": float(rms[2]), "dt": s.last_dt,
                "n_collisions": int(s.coll_since_sample),
                "max_overlap": float(s.overlap_since_sample), "n_steps": int(s.n_steps)}

    # --- checkpoints ------------------------------------------------------------------------

    def checkpoint(self) -> dict:
        """Everything needed to continue bit for bit."""
        return self.state.to_checkpoint()

    @classmethod
    def resume(cls, path) -> Simulation:
        """A simulation restored from the checkpoint of a run file, ready to ``run`` on."""
        run = open_run(path)
        if not run.checkpoint:
            raise ConfigError(f"{path} holds no checkpoint to resume from.")
        state = State.from_checkpoint(run.checkpoint, source=f"The checkpoint of {path}")
        sim = cls.from_state(run.ring_config(), state)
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
            self._bind(self.config.replace(**changes))
        cfg = self.config
        s = self.state
        t_end = cadence.on_cadence(cfg.orbits * units.T_ORBIT,
                                   (cfg.sample_every, cfg.snapshot_every, cfg.checkpoint_every))
        if self.writer is None:
            self._open_writer(output, force)
        else:
            self.writer.set_config(cfg.to_dict())
        bar = RunProgress(self, t_end) if progress else None
        try:
            while s.t < t_end - cadence.slack(t_end):
                if self._step_towards(self._next_event(t_end)):
                    self._record_events(final=s.t >= t_end - cadence.slack(t_end))
                    if bar is not None:
                        bar.update()
        finally:
            if bar is not None:
                bar.close()
        return open_run(self.writer.path)

    def _next_event(self, t_end: float) -> float:
        """The time of the next sample, snapshot, checkpoint or the end."""
        cfg, s = self.config, self.state
        return min(cadence.event_time(s.i_sample, cfg.sample_every),
                   cadence.event_time(s.i_snapshot, cfg.snapshot_every),
                   cadence.event_time(s.i_checkpoint, cfg.checkpoint_every), t_end)

    def _step_towards(self, t_next: float) -> bool:
        """One step of the integrator's size, shortened to land exactly on t_next when it
        would reach it (or split in two even steps rather than a long one and a sliver);
        returns whether it landed."""
        s = self.state
        prep = self.prepare()
        h = h_crit = self.timestep(prep)
        remaining = t_next - s.t
        landing = h >= remaining - cadence.slack(s.t)
        if landing:
            h = remaining
        elif h > 0.5 * remaining:
            h = 0.5 * remaining
        n_coll, overlap = self.step(h, prep)
        s.last_dt = h_crit  # the sample reports the criteria's step, not the shortened one
        if landing:
            s.t = t_next
        s.coll_since_sample += n_coll
        s.overlap_since_sample = max(s.overlap_since_sample, overlap)
        return landing

    def _open_writer(self, output, force: bool) -> None:
        path = output if output is not None else default_output_path()
        with self.timers("io"):
            self.writer = RunWriter.create(path, self.config.to_dict(), force=force,
                                           extra_attrs={"threads": numba.get_num_threads()})
        self._record_events(force_snapshot=True)

    def _record_events(self, force_snapshot: bool = False, final: bool = False) -> None:
        cfg = self.config
        s = self.state
        t = s.t
        with self.timers("io"):
            if cadence.is_due(t, s.i_sample, cfg.sample_every):
                self.writer.append_sample(self.sample())
                s.coll_since_sample = 0
                s.overlap_since_sample = 0.0
                s.i_sample = cadence.next_index(t, cfg.sample_every)
            snap_due = cadence.is_due(t, s.i_snapshot, cfg.snapshot_every)
            if snap_due or force_snapshot or final:
                self.writer.add_snapshot(t, s.pos, s.vel, s.ids)
                if snap_due:
                    s.i_snapshot = cadence.next_index(t, cfg.snapshot_every)
            ck_due = cadence.is_due(t, s.i_checkpoint, cfg.checkpoint_every)
            if ck_due:
                s.i_checkpoint = cadence.next_index(t, cfg.checkpoint_every)
            if ck_due or force_snapshot or final:
                self.writer.commit(self.checkpoint())


def _particles(pos, vel):
    """Given particles as contiguous float64 (N, 3) arrays; ConfigError if they are not."""
    pos = np.array(pos, dtype=np.float64, order="C")
    vel = np.array(vel, dtype=np.float64, order="C")
    if pos.ndim != 2 or pos.shape[1] != 3 or vel.shape != pos.shape or len(pos) == 0:
        raise ConfigError(f"pos and vel must be (N, 3) arrays of the same shape; got "
                          f"{pos.shape} and {vel.shape}.")
    if not (np.isfinite(pos).all() and np.isfinite(vel).all()):
        raise ConfigError("pos and vel must be finite.")
    return pos, vel
