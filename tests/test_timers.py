"""The simulation's timer categories (core/timers.py): exclusive nesting, so a step's
categories add up to its wall time; blocks are reused, so re-entering a category (nested in
itself, or after an exception) must charge each interval once."""

import time

import pytest

from ringbox.core.timers import Timers


def _busy(seconds):
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def test_nested_categories_are_exclusive_and_add_up_to_the_wall_time():
    t = Timers()
    t0 = time.perf_counter()
    with t("integrator"):
        _busy(0.02)
        with t("gravity"):
            _busy(0.03)
            with t("gravity"):  # the same block, nested in itself
                _busy(0.01)
        _busy(0.02)
    wall = time.perf_counter() - t0
    s = t.seconds
    assert s["gravity"] == pytest.approx(0.04, abs=0.01)
    assert s["integrator"] == pytest.approx(0.04, abs=0.01)
    assert s["gravity"] + s["integrator"] == pytest.approx(wall, abs=1e-3)
    assert t("gravity") is t("gravity")


def test_an_exception_leaves_the_stack_balanced():
    t = Timers()
    with pytest.raises(RuntimeError):
        with t("io"):
            _busy(0.01)
            raise RuntimeError
    assert t._stack == []
    _busy(0.01)  # outside every category: charged to none
    with t("io"):
        pass
    assert t.seconds["io"] == pytest.approx(0.01, abs=0.005)
    t.reset()
    assert not any(t.seconds.values())
