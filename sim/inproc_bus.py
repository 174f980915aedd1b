"""An in-process stand-in for a Zenoh session, delivering on the running asyncio loop.

:class:`InprocBus` has the part of ``zenoh.Session`` the gateway and the demo use:
``declare_publisher(key, **kw)`` (``.put(payload)``, ``.undeclare()``), ``declare_subscriber(key,
callback)`` (the callback gets a sample with ``.payload.to_bytes()``, ``.payload.to_string()`` and
``.key_expr``) and ``declare_queryable(key, handler)`` (declared, never queried: the gateway's query
handler blocks its caller until the gateway's loop has answered, which on one thread would wait
for itself; a virtual run calls ``Gateway.command`` on the loop instead). Key expressions match as
Zenoh's do for ``*`` (one chunk) and ``**`` (any number of chunks).

A put is delivered to every subscriber whose key matches, ``latency_s`` later on the loop's clock
(a :class:`sim.virtual_loop.VirtualTimeLoop`: virtual time), in the order of the puts, as one
Zenoh publisher's samples arrive in order. Nothing crosses a thread or a socket.
"""

from __future__ import annotations

import asyncio
import collections
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

log = logging.getLogger(__name__)

__all__ = ["InprocBus", "Payload", "Sample", "key_matches"]


class Payload(bytes):
    """A sample's payload: bytes with ``zenoh.ZBytes``' accessors."""

    def to_bytes(self) -> bytes:
        return bytes(self)

    def to_string(self) -> str:
        return self.decode("utf-8")


@dataclass(frozen=True)
class Sample:
    """What a subscriber's callback gets."""

    key_expr: str
    payload: Payload


def key_matches(expr: str, key: str) -> bool:
    """Whether key expression ``expr`` (chunks, ``*``, ``**``) matches the concrete ``key``."""
    return _match(expr.split("/"), key.split("/"))


def _match(e: list[str], k: list[str]) -> bool:
    if not e:
        return not k
    if e[0] == "**":
        return any(_match(e[1:], k[i:]) for i in range(len(k) + 1))
    if not k:
        return False
    return (e[0] == "*" or e[0] == k[0]) and _match(e[1:], k[1:])


class _Declared:
    def __init__(self, bus: InprocBus, key: str) -> None:
        self._bus = bus
        self.key_expr = key
        self.undeclared = False

    def undeclare(self) -> None:
        self.undeclared = True


class _Subscriber(_Declared):
    def __init__(self, bus: InprocBus, key: str, callback: Callable[[Sample], Any]) -> None:
        super().__init__(bus, key)
        self.callback = callback


class _Publisher(_Declared):
    def put(self, payload: bytes | str, **_: Any) -> None:
        if self.undeclared:
            raise RuntimeError(f"put on the undeclared publisher of {self.key_expr}")
        self._bus.put(self.key_expr, payload)


class InprocBus:
    """The Zenoh subset of the gateway and the demo, in process (see the module text).

    Parameters
    ----------
    latency_s : float
        Delivery delay of every sample, s (loop clock). Defaults to 100 us (Zenoh between two
        processes of one machine).
    """

    def __init__(self, latency_s: float = 100e-6) -> None:
        if latency_s < 0:
            raise ValueError(f"latency_s = {latency_s}: expected >= 0")
        self.latency_s = latency_s
        self._subs: list[_Subscriber] = []
        self.queryables: list[tuple[str, Callable[[Any], None]]] = []
        self._queue: collections.deque[tuple[float, _Subscriber, Sample]] = collections.deque()
        self._timer: asyncio.TimerHandle | None = None
        self.puts = 0
        self.delivered = 0

    # -- the zenoh.Session subset
    def declare_publisher(self, key: str, **_: Any) -> _Publisher:
        return _Publisher(self, str(key))

    def declare_subscriber(self, key: str, callback: Callable[[Sample], Any], **_: Any) -> Any:
        sub = _Subscriber(self, str(key), callback)
        self._subs.append(sub)
        return sub

    def declare_queryable(self, key: str, handler: Callable[[Any], None], **_: Any) -> Any:
        self.queryables.append((str(key), handler))
        return _Declared(self, str(key))

    def close(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        self._queue.clear()
        self._subs.clear()

    def __enter__(self) -> InprocBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- delivery
    def put(self, key: str, payload: bytes | str) -> None:
        """Deliver ``payload`` on ``key`` to the matching subscribers, ``latency_s`` from now."""
        loop = asyncio.get_running_loop()
        data = Payload(payload.encode("utf-8") if isinstance(payload, str) else payload)
        due = loop.time() + self.latency_s
        self.puts += 1
        for sub in self._subs:
            if not sub.undeclared and key_matches(sub.key_expr, key):
                self._queue.append((due, sub, Sample(key, data)))
        if self._queue and self._timer is None:
            self._timer = loop.call_at(self._queue[0][0], self._deliver)

    def _deliver(self) -> None:
        """Deliver what is due (FIFO: one timer for the head, never two samples reordered)."""
        self._timer = None
        loop = asyncio.get_running_loop()
        q = self._queue
        end = loop.time() + 1e-9
        while q and q[0][0] <= end:
            _, sub, sample = q.popleft()
            if sub.undeclared:
                continue
            self.delivered += 1
            try:
                sub.callback(sample)
            except Exception:  # a subscriber's bug must not stop delivery to the others
                log.exception("subscriber of %s failed on %s", sub.key_expr, sample.key_expr)
        if q:
            self._timer = loop.call_at(q[0][0], self._deliver)
