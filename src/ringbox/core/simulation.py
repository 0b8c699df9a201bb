"""The simulation loop: cadences, boundaries, collisions, the run file, progress.

A ``Simulation`` holds a ``State`` (state.py) and three parts chosen by name from their
registries: the integrator (integrators/), the self-gravity solver bound to the box
(gravity/) and the collision law (collision_laws.py). It knows nothing of how any of them
works. One step::

    prep = integrator.prepare(state); h = integrator.timestep(state, prep)
    x1, v1, g1, jg1 = integrator.advance(state, h, prep, collide)  # asks the solver for
                                                    # gravity; SEI: collide within the step
    box.wrap(x1, v1, t1); resolve_collisions(x1, v1, ..., law)  # the loop's own work
                                                    # (resolve_collisions_sized with radii)
    g1, jg1 = integrator.after_collisions(...)                # e.g. Hermite's gravity update

Everything that happens on a cadence (timeseries samples, snapshots, checkpoints, the end)
happens at an exact time: the step before it is shortened to land on it, so a run killed and
resumed from a checkpoint takes the very same steps as one that never stopped (cadence.py).
Time spent is charged to categories (timers.py), read by ``ringbox bench``.

Two things stop a run before its end, each after committing what it has: SIGINT, SIGTERM or
SIGHUP, between two steps (signals.py: a checkpoint of the state reached, then
``RunInterrupted``, a KeyboardInterrupt), and a runaway state (runaway.py: overlaps deeper than
``OVERLAP_STOP`` of a diameter or a non-finite position or velocity; the checkpoint of the last
good state and a snapshot of the one that ran away, then ``RunawayError``). Overlaps deeper than
``OVERLAP_WARN`` only add a record to ``sim.warnings``, which the run file's checkpoint holds.
"""

from __future__ import annotations

import json
import math
import warnings
from contextlib import contextmanager

import numba
import numpy as np

from . import cadence, runaway, transport, units
from .box import ShearingBox, peculiar
from .collision_laws import make_law
from .config import ConfigError, RingConfig
from .contacts import ContactList
from .gravity import make_gravity
from .initial import initial_conditions
from .integrators import make_integrator
from .kernels.collisions import (
    N_TALLY,
    TALLY_DISSIPATED,
    TALLY_EPS,
    TALLY_FLUX_XY,
    TALLY_OVERLAP_WORK,
    resolve_collisions,
    resolve_collisions_sized,
)
from .kernels.hill import derivatives
from .memory import check_memory
from .progress import RunProgress
from .runfile import RunWriter, default_output_path, open_run
from .signals import RunInterrupted, StopSignals, deferred_signals
from .sizes import masses_of
from .state import State
from .timers import Timers

_NONE_CHANGED = np.empty(0, dtype=np.int64)


class Simulation:
    """A shearing-box ring simulation (docs/design.md: the architecture).

    ``Simulation(cfg)`` draws initial conditions from ``cfg.seed`` (radii too, with a size
    distribution); ``Simulation(cfg, pos=..., vel=...)`` starts from given particles (full
    velocities, shear included), and n is then their number; ``radius`` (N,) gives them their
    own radii in r_h, at most cfg.r_p (the largest, which defines the unit of mass: masses are
    3/2 (r / r_p)^3, sizes.py), else they are equal spheres of radius cfg.r_p. ``t`` is the
    start time (the shearing images' offset depends on it).
    """

    def __init__(self, config: RingConfig, pos=None, vel=None, *, t: float = 0.0,
                 radius=None):
        if (pos is None) != (vel is None):
            raise ConfigError("Give both pos and vel, or neither.")
        if radius is not None and pos is None:
            raise ConfigError("radius goes with given particles (pos and vel); drawn ones "
                              "take theirs from the config's size distribution.")
        rng_state = None
        t = float(t)
        if not np.isfinite(t):
            raise ConfigError(f"t must be finite, got {t!r}.")
        # The set-up's kernels (initial conditions, the first gravity) take seconds at large N:
        # a signal meanwhile is held until they are done (signals.py), then acted on as usual.
        with deferred_signals():
            if pos is not None:
                pos, vel = _particles(pos, vel)
                if config.n != len(pos):
                    config = config.replace(n=len(pos))
                if radius is None and not config.sizes.uniform:
                    raise ConfigError(
                        f"size_distribution = {config.size_distribution!r} draws radii only with "
                        "the initial conditions; give the particles' radii (radius=) with pos "
                        "and vel, or a config of equal sizes.")
                radius = _radii(radius, len(pos), config)
                check_memory(config)  # the cell grids and the step's arrays are still to come
            else:
                pos, vel, radius, rng = initial_conditions(config)
                rng_state = json.dumps(rng.bit_generator.state)
            mass = None if radius is None else masses_of(radius, config.r_p)
            self.timers = Timers()
            self._bind(config, radius, mass)
            self.box.wrap(pos, vel, t)
            if self.integrator.uses_jerk:
                g, jg = self.gravity.acc_jerk(pos, vel, t)
            else:  # the jerk would be discarded: SEI carries zeros (integrators/sei.py)
                jg = np.zeros_like(pos)
                g = self.gravity.acc(pos, vel, t) if self.gravity.active else np.zeros_like(pos)
        self.state = State(pos, vel, g, jg, ids=np.arange(len(pos), dtype=np.int64), t=t,
                           rng_state=rng_state, radius=radius, mass=mass)
        self.writer: RunWriter | None = None
        self._committed_steps: int | None = None

    def _bind(self, config: RingConfig, radius=None, mass=None) -> None:
        """Choose the parts by name for this config; the box (and the particles' masses, None
        for equal ones) is bound to the solver once."""
        self.config = config
        self.box = ShearingBox(config.lx, config.ly)
        self.gravity = make_gravity(config, self.box, mass)
        self.integrator = make_integrator(config, self.gravity, self.timers, radius)
        self.law = make_law(config)
        self._law_args = self.law.kernel_args()

    @classmethod
    def from_state(cls, config: RingConfig, state: State) -> Simulation:
        """A simulation that continues ``state`` exactly (its carried forces included)."""
        if state.n != config.n:
            raise ConfigError(f"The state holds {state.n} particles, the config n = {config.n}.")
        check_memory(config)
        sim = cls.__new__(cls)
        sim.timers = Timers()
        sim._bind(config, state.radius, state.mass)
        sim.state = state
        sim.writer = None
        sim._committed_steps = None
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
    warnings = property(lambda self: self.state.warnings)
    radius = property(lambda self: self.state.radius)  # None: equal spheres of radius r_p
    mass = property(lambda self: self.state.mass)  # None: equal masses units.MASS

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
        n_coll, overlap, _eps, new = self._try_step(h, prep)
        self._accept(h, *new)
        return n_coll, overlap

    def _try_step(self, h: float, prep):
        """The step of ``step`` without touching the state: (collisions, deepest overlap, the
        collision kernel's tallies (TALLY_*: the sum of their epsilons, ...; None without
        collisions), the new (pos, vel, g, jg, t)). Every array it returns is new, so
        the state stays the last good one until ``_accept``."""
        s = self.state
        if prep is None:
            prep = self.prepare()
        t1 = s.t + h
        c = self.integrator.collision_checks
        contacts = None
        if c > 1 and self.config.collisions:
            contacts = ContactList(self.box, 2.0 * (self.config.r_p if s.radius is None
                                                    else float(s.radius.max())))
        checks = _Checks(self, contacts)
        x1, v1, g1, jg1 = self.integrator.advance(s, h, prep,
                                                  checks if self.config.collisions else None)
        n_coll, overlap, changed, old_pos, old_vel, tally = self._boundaries_and_collisions(
            x1, v1, t1, h / c, contacts, final=True)
        g1, jg1 = self.integrator.after_collisions(x1, v1, t1, g1, jg1, changed, old_pos,
                                                   old_vel)
        n_coll, overlap, tally = checks.total(n_coll, overlap, tally)
        return n_coll, overlap, tally, (x1, v1, g1, jg1, t1, self.integrator.carried())

    def _accept(self, h: float, x1, v1, g1, jg1, t1, carried: dict) -> None:
        s = self.state
        s.pos, s.vel, s.g, s.jg, s.t = x1, v1, g1, jg1, t1
        for key, value in carried.items():
            setattr(s, key, value)
        s.n_steps += 1
        s.last_dt = h

    def _boundaries_and_collisions(self, x1, v1, t1, h=0.0, contacts=None, final=True):
        """Wrap the stepped state at t1, then resolve collisions in place (those that touched
        within the h since the last check at their contact time, with collision_backtrack);
        returns resolve_collisions' (n, overlap, changed, old_pos, old_vel) and its tallies
        (the TALLY_* array: the sum of the epsilons applied, the flux, the energies). With a
        step's ``contacts`` (contacts.py) the pairs are its candidates, and the state is
        wrapped only after the ``final`` check of the step (the list wraps it when it
        searches again)."""
        cfg = self.config
        if contacts is not None:
            tally = np.zeros(N_TALLY)
            backtrack = float(h) if cfg.collision_backtrack else 0.0
            s = self.state
            with self.timers("collisions"):
                out = contacts.resolve(x1, v1, t1, 2.0 * cfg.r_p if s.radius is None
                                       else s.radius, s.mass, self._law_args,
                                       cfg.collision_sweeps, tally, backtrack)
            if final:
                with self.timers("boundaries"):
                    self.box.wrap(x1, v1, t1)
            return (*out, tally)
        with self.timers("boundaries"):
            self.box.wrap(x1, v1, t1)
        if not cfg.collisions:
            return 0, 0.0, _NONE_CHANGED, None, None, None
        tally = np.zeros(N_TALLY)
        backtrack = float(h) if cfg.collision_backtrack else 0.0
        s = self.state
        with self.timers("collisions"):
            if s.sized:
                out = resolve_collisions_sized(x1, v1, *self.box.kernel_args(t1), s.radius,
                                               s.mass, self._law_args, cfg.collision_sweeps,
                                               tally, backtrack)
            else:
                out = resolve_collisions(x1, v1, *self.box.kernel_args(t1), 2.0 * cfg.r_p,
                                         self._law_args, cfg.collision_sweeps, tally,
                                         backtrack)
        if len(out[2]):
            with self.timers("boundaries"):
                self.box.wrap(x1, v1, t1)  # overlap removal can push a particle across a face
        return (*out, tally)

    # --- measurements -----------------------------------------------------------------------

    def sample(self) -> dict:
        """One timeseries row: rms peculiar velocities, number-weighted (vx_rms, ...) and
        mass-weighted (vx_rms_m, ...: sqrt(sum m u^2 / sum m), the same for equal masses), and
        the step statistics since the last (dt is the step the criteria chose, before landing
        on a cadence time shortened it; mean_epsilon the mean coefficient of restitution of the
        impacts, NaN when none)."""
        s = self.state
        u = peculiar(s.pos, s.vel)
        rms = np.sqrt(np.mean(u * u, axis=0))
        rms_m = rms if not s.sized else np.sqrt(s.mass @ (u * u) / np.sum(s.mass))
        mean_eps = s.eps_since_sample / s.coll_since_sample if s.coll_since_sample else math.nan
        row = {"t": s.t, "vx_rms": float(rms[0]), "vy_rms": float(rms[1]),
               "vz_rms": float(rms[2]), "dt": s.last_dt,
               "n_collisions": int(s.coll_since_sample),
               "max_overlap": float(s.overlap_since_sample), "n_steps": int(s.n_steps),
               "mean_epsilon": float(mean_eps), "vx_rms_m": float(rms_m[0]),
               "vy_rms_m": float(rms_m[1]), "vz_rms_m": float(rms_m[2])}
        if self.config.record_viscosity:
            row.update(self.transport(u))
        return row

    def transport(self, u=None) -> dict[str, float]:
        """The viscosity and energy-budget columns of a sample now (core/transport.py): the
        gravitational flux from the solver at the current state, the collisional one and the
        energies from the tallies since the last sample. u: the peculiar velocities, if
        already computed."""
        s = self.state
        if u is None:
            u = peculiar(s.pos, s.vel)
        with self.timers("transport"):
            grav = float(self.gravity.stress(s.pos, s.vel, s.t)[1])
            return transport.sample_columns(u, s.mass, grav, s.flux_since_sample,
                                            s.dissipated_since_sample,
                                            s.overlap_work_since_sample,
                                            s.t - s.t_last_sample)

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

        Cadences are in orbits and default to the config's. ``force`` replaces an existing
        ``output`` (the CLI's ``--force``); ``progress=True`` draws a progress bar (simulated
        time, speed, time left) on stderr. Returns the open run (``Run``).

        Run in the main thread, SIGINT, SIGTERM and SIGHUP stop it between two steps (the stop
        waits for the step under way: seconds at N 1e5, and numba's compilation of its kernels
        on a first run): the state reached is committed as the
        checkpoint, which resumes bit for bit, and ``RunInterrupted`` (a KeyboardInterrupt) is
        raised; signals while that commit is made wait for it. A runaway state (overlaps past
        ``runaway.OVERLAP_STOP`` of a diameter, or non-finite) raises ``RunawayError`` after
        committing the last good state's checkpoint and a snapshot of the state that ran away;
        overlaps past ``runaway.OVERLAP_WARN`` add a record to ``self.warnings`` (and the
        file's checkpoint) and a ``RunawayWarning``.
        """
        changes = {k: v for k, v in (("orbits", orbits), ("snapshot_every", snapshot_every),
                                     ("checkpoint_every", checkpoint_every),
                                     ("sample_every", sample_every)) if v is not None}
        if changes:
            self._bind(self.config.replace(**changes), self.state.radius, self.state.mass)
        cfg = self.config
        s = self.state
        t_end = cadence.on_cadence(cfg.orbits * units.T_ORBIT,
                                   (cfg.sample_every, cfg.snapshot_every, cfg.checkpoint_every))
        # From here to the end signals only set stop.signum; the loop acts on it between steps.
        with StopSignals() as stop:
            if self.writer is None:
                self._open_writer(output, force)
            else:
                self.writer.set_config(cfg.to_dict())
            bar = RunProgress(self, t_end) if progress else None
            try:
                with _warnings_shown_by(bar):
                    while s.t < t_end - cadence.slack(t_end):
                        if stop.signum is not None:
                            self._stop_on_signal(stop.signum)
                        if self._step_towards(self._next_event(t_end)):
                            self._record_events(final=s.t >= t_end - cadence.slack(t_end))
                            if bar is not None:
                                bar.update()
                if stop.signum is not None:  # it came during the last step or the last commit
                    raise RunInterrupted(stop.signum, s.t, self.writer.path, finished=True)
            finally:
                if bar is not None:
                    bar.close()
                # let the file go between runs (a notebook's sim must not block a resume
                # elsewhere); a later run of this sim takes it back at its first commit
                if self.writer is not None:
                    self.writer.close()
        return open_run(self.writer.path)

    def _stop_on_signal(self, signum: int) -> None:
        """Commit the state reached (unless that was just done) and raise RunInterrupted."""
        if self._committed_steps != self.state.n_steps:
            self._commit()
        raise RunInterrupted(signum, self.state.t, self.writer.path)

    def _commit(self) -> None:
        with self.timers("io"):
            self.writer.commit(self.checkpoint())
        self._committed_steps = self.state.n_steps

    def _next_event(self, t_end: float) -> float:
        """The time of the next sample, snapshot, checkpoint or the end."""
        cfg, s = self.config, self.state
        return min(cadence.event_time(s.i_sample, cfg.sample_every),
                   cadence.event_time(s.i_snapshot, cfg.snapshot_every),
                   cadence.event_time(s.i_checkpoint, cfg.checkpoint_every), t_end)

    def _step_towards(self, t_next: float) -> bool:
        """One step of the integrator's size, shortened to land exactly on t_next when it
        would reach it (or split in two even steps rather than a long one and a sliver);
        returns whether it landed. A step that runs away is not taken (``_ran_away``)."""
        s = self.state
        prep = self.prepare()
        h = h_crit = self.timestep(prep)
        remaining = t_next - s.t
        landing = h >= remaining - cadence.slack(s.t)
        if landing:
            h = remaining
        elif h > 0.5 * remaining:
            h = 0.5 * remaining
        n_coll, overlap, tally, new = self._try_step(h, prep)
        if not _finite(new[0], new[1]):
            self._ran_away(new, runaway.non_finite_error(
                self.config, new[4], h, s.t, self.writer.path))
        if overlap > runaway.OVERLAP_STOP:
            self._ran_away(new, runaway.overlap_error(
                self.config, new[4], overlap, h, s.t, self.writer.path))
        self._accept(h, *new)
        s.last_dt = h_crit  # the sample reports the criteria's step, not the shortened one
        if landing:
            s.t = t_next
        s.coll_since_sample += n_coll
        if tally is not None:
            s.eps_since_sample += tally[TALLY_EPS]
            s.flux_since_sample += tally[TALLY_FLUX_XY]
            s.dissipated_since_sample += tally[TALLY_DISSIPATED]
            s.overlap_work_since_sample += tally[TALLY_OVERLAP_WORK]
        s.overlap_since_sample = max(s.overlap_since_sample, overlap)
        if overlap > runaway.OVERLAP_WARN and not any(w["kind"] == "overlap"
                                                      for w in self.warnings):
            record = runaway.warning_record(self.config, s.t, overlap, h)
            self.warnings.append(record)
            warnings.warn(record["message"], runaway.RunawayWarning, stacklevel=3)
        return landing

    def _ran_away(self, new, error: runaway.RunawayError) -> None:
        """Commit the last good state (the current one: the step was not taken) as the
        checkpoint, with a snapshot of the state the step produced, and raise error."""
        x1, v1, t1 = new[0], new[1], new[4]
        self.writer.add_snapshot(t1, x1, v1, self.state.ids)
        self.warnings.append({"kind": "runaway", "cause": error.kind, "t": float(t1),
                              "depth": error.depth if math.isfinite(error.depth) else None,
                              "step": float(error.step), "message": str(error)})
        self._commit()
        raise error

    def _open_writer(self, output, force: bool) -> None:
        path = output if output is not None else default_output_path()
        with self.timers("io"):
            s = self.state
            particles = {"id": s.ids, "radius": s.radius, "mass": s.mass} if s.sized else None
            self.writer = RunWriter.create(path, self.config.to_dict(), force=force,
                                           extra_attrs={"threads": numba.get_num_threads()},
                                           particles=particles)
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
                s.eps_since_sample = 0.0
                s.flux_since_sample = 0.0
                s.dissipated_since_sample = 0.0
                s.overlap_work_since_sample = 0.0
                s.t_last_sample = t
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
                self._commit()


class _Checks:
    """The collision checks an integrator makes within a step (``collide`` of
    integrators/base.py), each the loop's own (``_boundaries_and_collisions``), summed with the
    step's last."""

    def __init__(self, sim: Simulation, contacts=None):
        self._sim = sim
        self._contacts = contacts
        self._n = 0
        self._overlap = 0.0
        self._tally = None

    def __call__(self, x, v, t, since) -> None:
        n, overlap, _changed, _old_pos, _old_vel, tally = \
            self._sim._boundaries_and_collisions(x, v, t, since, self._contacts, final=False)
        self._n += n
        self._overlap = max(self._overlap, overlap)
        self._tally = tally if self._tally is None else self._tally + tally

    def total(self, n, overlap, tally):
        """(collisions, deepest overlap, tallies) of the whole step, its last check's given."""
        if self._tally is not None:
            tally = self._tally + tally
        return self._n + n, max(self._overlap, overlap), tally


def _finite(pos, vel) -> bool:
    """Whether every position and velocity is finite. A sum is finite when every term is and
    costs one pass with no temporary; only a non-finite sum (or one that overflowed) is looked
    at element by element."""
    with np.errstate(over="ignore", invalid="ignore"):
        if math.isfinite(float(pos.sum()) + float(vel.sum())):
            return True
    return bool(np.isfinite(pos).all() and np.isfinite(vel).all())


@contextmanager
def _warnings_shown_by(bar):
    """While a progress bar owns stderr, it shows RunawayWarnings as one line above itself;
    other warnings go where they went."""
    if bar is None:
        yield
        return
    with warnings.catch_warnings():
        shown = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, runaway.RunawayWarning):
                bar.note(f"ringbox: warning: {message}")
            else:
                shown(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        yield


def _radii(radius, n: int, config: RingConfig):
    """Given radii as a contiguous float64 (n,) array in (0, r_p]; None when not given or when
    every one is r_p (the equal-sphere path, bit for bit). ConfigError otherwise."""
    if radius is None:
        return None
    r = np.array(radius, dtype=np.float64, order="C").reshape(-1)
    if np.shape(radius) != (n,):
        raise ConfigError(f"radius must be an ({n},) array, one per particle; got shape "
                          f"{np.shape(radius)}.")
    if not (np.isfinite(r).all() and (r > 0).all()):
        raise ConfigError("radius must be finite and positive.")
    if r.max() > config.r_p:
        raise ConfigError(
            f"The largest radius {r.max():.6g} r_h exceeds the config's r_p = {config.r_p:.6g} "
            "(the largest radius, 1 / (2 rh_ratio), which sets the unit of mass); lower "
            f"rh_ratio to {0.5 / r.max():.6g} or less."
        )
    return None if (r == config.r_p).all() else r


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
