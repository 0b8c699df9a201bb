"""Wall-clock time by category, kept by the simulation itself (REBOUND's profiling categories).

``with timers("gravity"): ...`` charges the block to "gravity". Categories nest exclusively:
entering one pauses the enclosing one, so the categories of a step add up to the step's wall
time and none is counted twice (the integrator's own arithmetic is what is left of
"integrator" once its gravity calls are charged to "gravity"). ``ringbox bench`` reads them;
nothing in the physics does.
"""

from __future__ import annotations

from time import perf_counter

# the categories the simulation charges (a new one needs no registration: any name works)
CATEGORIES = ("integrator", "gravity", "gravity_near", "gravity_update", "boundaries",
              "collisions", "io", "transport")


class Timers:
    """Seconds per category (``timers.seconds``), exclusive of nested categories."""

    def __init__(self):
        self.seconds: dict[str, float] = dict.fromkeys(CATEGORIES, 0.0)
        self._stack: list[str] = []
        self._mark = 0.0
        # one block per category, reused: a step enters about 16, and a block holds no state
        # of its own (the stack does), so none is allocated per use (0.5 us of about 2 each)
        self._blocks: dict[str, _Block] = {}

    def reset(self) -> None:
        self.seconds = dict.fromkeys(CATEGORIES, 0.0)

    def __call__(self, category: str) -> _Block:
        block = self._blocks.get(category)
        if block is None:
            block = self._blocks[category] = _Block(self, category)
        return block

    def _switch(self, now: float) -> None:
        """Charge the time since the last switch to the category on top of the stack."""
        if self._stack:
            name = self._stack[-1]
            self.seconds[name] = self.seconds.get(name, 0.0) + (now - self._mark)
        self._mark = now


class _Block:
    __slots__ = ("_timers", "_category")

    def __init__(self, timers: Timers, category: str):
        self._timers = timers
        self._category = category

    def __enter__(self):
        t = self._timers
        t._switch(perf_counter())
        t._stack.append(self._category)

    def __exit__(self, *exc):
        t = self._timers
        t._switch(perf_counter())
        t._stack.pop()
        return False
