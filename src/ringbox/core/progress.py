"""The progress bar of a run: simulated time and speed, to stderr.

A bar that cannot be written (its terminal hung up: SIGHUP, a closed pipe) goes quiet instead of
failing: the run's own ending (a checkpoint, a message, the exit status) is what matters.
"""

from __future__ import annotations

import contextlib
import time

from . import units


class RunProgress:
    """A rich progress bar over a simulation's time, up to t_end (1/Omega)."""

    def __init__(self, sim, t_end: float):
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
        self._quiet = False

    def _write(self, fn, *args, **kwargs):
        if self._quiet:
            return
        try:
            fn(*args, **kwargs)
        except OSError:
            self._quiet = True

    def update(self, force: bool = False):
        now = time.perf_counter()
        if not force and now - self._last < 0.2 and self.sim.t < self.t_end:
            return
        self._last = now
        wall = max(now - self.wall0, 1e-9)
        steps = self.sim.n_steps - self.steps0
        orbits_per_min = (self.sim.t - self.t0) / units.T_ORBIT / wall * 60.0
        speed = (f"{steps * self.sim.n / wall:.3g} particle-steps/s, "
                 f"{orbits_per_min:.2f} orbits/min")
        self._write(self.progress.update, self.task, completed=self.sim.t,
                    t=self.sim.t / units.T_ORBIT, speed=speed)

    def note(self, text: str):
        """One line above the bar (a warning): never wrapped, so it stays one line."""
        self._write(self.progress.console.print, text, soft_wrap=True, markup=False,
                    highlight=False)

    def close(self):
        self.update(force=True)  # where the run ended or stopped
        with contextlib.suppress(OSError):  # stopped even when quiet: it ends its refresh thread
            self.progress.stop()
