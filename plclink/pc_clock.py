"""The PC clock of the PLC link, the gateway and clock sync: the running event loop's clock.

Every stamp the link, the gateway and :mod:`clocksync.sync` take (receipt of a target, the
bracket of a clock exchange, a fate, a status message, the pacing of the mailbox) comes from
``asyncio.get_running_loop().time()``. On an ordinary event loop that *is* ``time.monotonic()``
(``asyncio.BaseEventLoop.time``), so a live gateway keeps the machine's monotonic clock, the same
clock in every process of the machine. On a virtual-time loop (:mod:`simclock`) the same code
runs on simulated time, without a wall clock anywhere in the way.

Outside a running loop (a unit test calling a method directly) the functions fall back to
``time.monotonic``: the value an ordinary loop would have given.
"""

from __future__ import annotations

import asyncio
import time

__all__ = ["now_ns", "now_s"]


def now_s() -> float:
    """The running loop's time, s (``time.monotonic()`` outside a running loop)."""
    try:
        return asyncio.get_running_loop().time()
    except RuntimeError:
        return time.monotonic()


def now_ns() -> int:
    """The running loop's time, integer ns (``time.monotonic_ns()`` outside a running loop).

    On an ordinary loop this is ``round(time.monotonic() * 1e9)``: a float of seconds since boot
    resolves about 0.1 ns after days of uptime, so the stamp is the monotonic clock to the
    nanosecond. A
    virtual-time loop may give its exact integer clock through a ``time_ns()`` method, used when
    present.
    """
    try:
        loop = asyncio.get_running_loop()
    except RuntimeError:
        return time.monotonic_ns()
    exact = getattr(loop, "time_ns", None)
    if exact is not None:
        return int(exact())
    return round(loop.time() * 1e9)
