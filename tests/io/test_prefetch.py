"""prefetch(): order, exceptions and early stop of the background reader."""

from __future__ import annotations

import threading
import time

import pytest

from imac.io.prefetch import prefetch


def test_order_and_completeness() -> None:
    assert list(prefetch(iter(range(1000)), depth=3)) == list(range(1000))
    assert list(prefetch([])) == []


def test_producer_exception_reaches_consumer() -> None:
    def gen():
        yield 1
        raise ValueError("bad line")

    it = prefetch(gen())
    assert next(it) == 1
    with pytest.raises(ValueError, match="bad line"):
        next(it)


def test_stopping_the_consumer_stops_the_producer() -> None:
    produced = []

    def gen():
        for i in range(10**9):
            produced.append(i)
            yield i

    it = prefetch(gen(), depth=2)
    assert next(it) == 0
    it.close()
    time.sleep(0.3)
    n = len(produced)
    time.sleep(0.3)
    assert len(produced) == n < 10
    assert not any(t.name == "imac-prefetch" and t.is_alive() for t in threading.enumerate())


def test_the_module_and_the_function_are_both_reachable() -> None:
    """``import imac.io.prefetch`` gives the module (it was shadowed by the function)."""
    import types

    import imac.io
    import imac.io.prefetch as module

    assert isinstance(module, types.ModuleType)
    assert module.prefetch is imac.io.read_ahead
    assert list(imac.io.read_ahead(iter(range(5)))) == list(range(5))
