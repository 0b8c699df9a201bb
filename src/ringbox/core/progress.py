"""The progress bar of a run: simulated time and speed, to stderr.

A bar that cannot be written (its terminal hung up: SIGHUP, a closed pipe) goes quiet instead of
failing: the run's own ending (a checkpoint, a message, the exit status) is what matters.

The line is laid out each time it is drawn, at the width it is drawn at, so that the time
remaining is never the part cut off (rich shrinks every column of a line too wide for the
terminal, and the last one, the ETA, lost all but a digit at 80 columns): the simulated time
and the ETA are whole down to about 36 columns. The rest gives way in turn: the speed first
(particle-steps/s and orbits/min, then orbits/min, then nothing), then the bar (``BAR_MAX``
columns down to ``BAR_MIN``, then none), then the name.
"""

from __future__ import annotations

import contextlib
import time

from . import units

#: Widths of the bar, in columns: as wide as what the line leaves, up to BAR_MAX; narrower than
#: BAR_MIN it is left out (it says what the simulated time already says).
BAR_MIN, BAR_MAX = 10, 40


class _Layout:
    """One task's line, fitted to the width it is given (see the module docstring)."""

    def __init__(self, line, task):
        self.line = line
        self.task = task

    def __rich_measure__(self, console, options):
        from rich.measure import Measurement

        return Measurement(1, options.max_width)

    def __rich_console__(self, console, options):
        from rich.progress import BarColumn
        from rich.table import Table
        from rich.text import Text

        task, fields = self.task, self.task.fields
        name = Text("ringbox", style="bold")
        when = Text(f"t = {fields['t']:.2f} / {fields['end']:.2f} orbits")
        eta = self.line.eta.render(task)
        # what is left once the name, the time and the ETA have their place and their spaces
        room = options.max_width - (name.cell_len + when.cell_len + eta.cell_len + 2)
        speed = ""
        for text in (fields["speed"], fields["rate"]):
            if text and room - (len(text) + 1) >= BAR_MIN + 1:
                speed = text
                break
        if speed:
            room -= len(speed) + 1
        parts = [name] if room >= 0 else []
        if room >= BAR_MIN + 1:
            parts.append(BarColumn(bar_width=min(BAR_MAX, room - 1)).render(task))
        parts.append(when)
        if speed:
            parts.append(Text(speed))
        parts.append(eta)
        grid = Table.grid(padding=(0, 1))
        for _ in parts:
            grid.add_column(no_wrap=True)
        grid.add_row(*parts)
        yield grid


def _line_column():
    """A rich ProgressColumn that draws the whole line (``_Layout``)."""
    from rich.progress import ProgressColumn, TimeRemainingColumn

    class _Line(ProgressColumn):
        def __init__(self):
            super().__init__()
            self.eta = TimeRemainingColumn()

        def render(self, task):
            return _Layout(self, task)

    return _Line()


class RunProgress:
    """A rich progress bar over a simulation's time, up to t_end (1/Omega)."""

    def __init__(self, sim, t_end: float):
        from rich.console import Console
        from rich.progress import Progress

        self.sim = sim
        self.t_end = t_end
        self.wall0 = time.perf_counter()
        self.steps0 = sim.n_steps
        self.t0 = sim.t
        self.progress = Progress(_line_column(), transient=False,
                                 console=Console(stderr=True))
        self.progress.start()
        self.task = self.progress.add_task("run", total=t_end, completed=sim.t,
                                           t=sim.t / units.T_ORBIT, end=t_end / units.T_ORBIT,
                                           speed="", rate="")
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
        rate = f"{orbits_per_min:.2f} orbits/min"
        speed = f"{steps * self.sim.n / wall:.3g} particle-steps/s, {rate}"
        self._write(self.progress.update, self.task, completed=self.sim.t,
                    t=self.sim.t / units.T_ORBIT, speed=speed, rate=rate)

    def note(self, text: str):
        """One line above the bar (a warning): never wrapped, so it stays one line."""
        self._write(self.progress.console.print, text, soft_wrap=True, markup=False,
                    highlight=False)

    def close(self):
        self.update(force=True)  # where the run ended or stopped
        with contextlib.suppress(OSError):  # stopped even when quiet: it ends its refresh thread
            self.progress.stop()
