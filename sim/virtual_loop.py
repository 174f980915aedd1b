"""An asyncio event loop on virtual time: timers fire in order, no wall clock, no sleeping.

:class:`VirtualTimeLoop` is a ``SelectorEventLoop`` whose ``time()`` is a virtual clock (an
integer of nanoseconds inside; ``time_ns()`` gives it exactly). When the loop would wait for its
next timer, its selector does not sleep: it polls the real selector with a zero timeout (the
loop's self-pipe; a virtual run has no sockets) and moves the virtual clock on by the timeout the
loop asked for, to the next timer. So ``asyncio.sleep``, ``call_later``, ``asyncio.timeout`` and
``wait_for`` run on simulated time, as fast as the CPU executes the callbacks, and a callback takes
no virtual time however long it computes: the same program gives the same sequence of events on
any machine at any load.

A wait without a timeout (nothing ready, no timer) on this loop can never end: nothing outside
the loop moves it. The loop raises :class:`VirtualTimeStuck` instead of hanging.

Ideas from the ``looptime`` pytest plugin (fake loop time by a selector that does not sleep); this
one keeps the clock as integer nanoseconds so that timers at exact nanosecond instants (a PLC
scan every 1 ms) land exactly, and it has no wall-clock fallback: it never sleeps.

>>> import asyncio
>>> async def two_sleeps() -> float:
...     await asyncio.sleep(2.5)
...     await asyncio.sleep(0.5)
...     return asyncio.get_running_loop().time()
>>> run(two_sleeps(), start_ns=1_000_000_000)
4.0
"""

from __future__ import annotations

import asyncio
import logging
import selectors
from collections.abc import Coroutine
from typing import Any, TypeVar

log = logging.getLogger(__name__)

__all__ = ["VirtualTimeLimit", "VirtualTimeLoop", "VirtualTimeStuck", "run"]

T = TypeVar("T")


class VirtualTimeStuck(RuntimeError):
    """The loop has nothing ready and no timer: on virtual time it would wait forever."""


class VirtualTimeLimit(RuntimeError):
    """The virtual clock would pass the loop's ``limit_ns`` (a run that does not end)."""


class _NonSleepingSelector(selectors.BaseSelector):
    """A real selector polled with timeout 0; the timeout asked for advances the virtual clock."""

    def __init__(self, loop: VirtualTimeLoop, real: selectors.BaseSelector) -> None:
        self._loop = loop
        self._real = real

    def register(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.register(fileobj, events, data)

    def unregister(self, fileobj: Any) -> selectors.SelectorKey:
        return self._real.unregister(fileobj)

    def modify(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.modify(fileobj, events, data)

    def get_map(self) -> Any:
        return self._real.get_map()

    def close(self) -> None:
        self._real.close()

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        ready = self._real.select(0)
        if ready:
            return ready  # something to do now (the self-pipe): time does not move
        if timeout is None:
            raise VirtualTimeStuck(
                f"virtual time {self._loop.time_ns() / 1e9:.9f} s: nothing is ready and no timer "
                "is set, so nothing can ever happen again (a wait without a timeout on an event "
                "nothing will set?)"
            )
        if timeout > 0:
            self._loop.advance_ns(round(timeout * 1e9))
        return []


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    """A selector event loop on a virtual clock (see the module text).

    Parameters
    ----------
    start_ns : int
        The virtual clock at the start, ns. Defaults to 0.
    limit_ns : int or None
        The clock may not pass this, ns (:class:`VirtualTimeLimit`). Defaults to no limit.
    """

    def __init__(self, start_ns: int = 0, limit_ns: int | None = None) -> None:
        self._now_ns = int(start_ns)
        self._limit_ns = limit_ns
        super().__init__(_NonSleepingSelector(self, selectors.DefaultSelector()))
        # a timer is due once the clock is within this of it (asyncio.BaseEventLoop._run_once):
        # the clock moves by whole ns, rounded, so 1 ns covers the float rounding of ``when``
        self._clock_resolution = 1e-9

    def time(self) -> float:
        """The virtual clock, s (what asyncio's timers are on)."""
        return self._now_ns / 1e9

    def time_ns(self) -> int:
        """The virtual clock, integer ns (exact)."""
        return self._now_ns

    def advance_ns(self, dt_ns: int) -> None:
        """Move the virtual clock on by ``dt_ns`` >= 0 (the selector does, at each wait)."""
        if dt_ns < 0:
            raise ValueError(f"dt_ns = {dt_ns}: virtual time does not go back")
        t = self._now_ns + int(dt_ns)
        if self._limit_ns is not None and t > self._limit_ns:
            raise VirtualTimeLimit(
                f"virtual time would pass its limit {self._limit_ns / 1e9:.3f} s "
                f"(next timer at {t / 1e9:.3f} s)"
            )
        self._now_ns = t


def run(
    coro: Coroutine[Any, Any, T], start_ns: int = 0, limit_ns: int | None = None, **kw: Any
) -> T:
    """``asyncio.run`` on a fresh :class:`VirtualTimeLoop` (``kw``: ``asyncio.Runner``'s, e.g.
    ``debug``)."""
    with asyncio.Runner(loop_factory=lambda: VirtualTimeLoop(start_ns, limit_ns), **kw) as r:
        return r.run(coro)
