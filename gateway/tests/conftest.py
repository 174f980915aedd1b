"""Shared fixtures: a pair of Zenoh peer sessions on loopback, a running gateway, fate logs."""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
from collections.abc import AsyncIterator, Callable, Iterator
from dataclasses import dataclass
from typing import Any

import pytest
import zenoh

from clocksync.config import ClockSyncSection
from gateway import messages as m
from gateway.config import GatewayConfig, GatewaySection, ZenohSettings
from gateway.core import Gateway
from plclink.link import ModbusTarget
from plclink.plcmap import PlcMap
from testkit.fake_plc import FakePlc
from testkit.ports import free_port


@pytest.fixture(scope="session")
def zenoh_pair() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    """Session A (the gateways' side, listening) and B (the tests' side, connecting)."""
    port = free_port()
    a = zenoh.open(ZenohSettings("peer", [f"tcp/127.0.0.1:{port}"], []).to_zenoh())
    b = zenoh.open(ZenohSettings("peer", [], [f"tcp/127.0.0.1:{port}"]).to_zenoh())
    deadline = time.monotonic() + 10
    while not list(a.info.peers_zid()) and time.monotonic() < deadline:
        time.sleep(0.01)
    yield a, b
    b.close()
    a.close()


_unit_counter = [0]


def unique_unit(prefix: str = "t") -> str:
    _unit_counter[0] += 1
    return f"{prefix}{_unit_counter[0]}"


def make_config(unit: str, port: int, **gateway: object) -> GatewayConfig:
    return GatewayConfig(
        unit=unit,
        modbus=ModbusTarget(kind="tcp", host="127.0.0.1", port=port, timeout_s=0.2),
        gateway=GatewaySection(**gateway),  # type: ignore[arg-type]
        clocksync=ClockSyncSection(period_ms=20.0),
    )


class FateLog:
    """Every FateMessage published under weeder/<unit>/fates, seen from session B."""

    def __init__(self, session: zenoh.Session, unit: str) -> None:
        self.fates: list[m.FateMessage] = []
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(m.key_fates(unit), self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        fm = m.decode(m.FateMessage, sample.payload.to_bytes())
        with self._lock:
            self.fates.append(fm)

    def of(self, tid: int) -> list[m.Fate]:
        with self._lock:
            return [f.fate for f in self.fates if f.id == tid]

    def ids_with(self, fate: m.Fate) -> set[int]:
        with self._lock:
            return {f.id for f in self.fates if f.fate == fate}

    def of_id(self, tid: int) -> list[m.FateMessage]:
        with self._lock:
            return [f for f in self.fates if f.id == tid]

    def assert_one_outcome(self) -> None:
        """No target got two final outcomes: at most one of fired / missed / cleared /
        cancelled / expired per id, and no final fate after the PLC's outcome."""
        with self._lock:
            by_id: dict[int, list[m.FateMessage]] = {}
            for f in self.fates:
                by_id.setdefault(f.id, []).append(f)
        ends = m.PLC_OUTCOMES | {m.Fate.CANCELLED, m.Fate.EXPIRED}
        for tid, fs in by_id.items():
            names = [f.fate.value for f in fs]
            assert sum(f.fate in ends for f in fs) <= 1, f"target {tid}: {names}"
            plc = [i for i, f in enumerate(fs) if f.fate in m.PLC_OUTCOMES]
            if plc:
                assert not [f for f in fs[plc[0] + 1 :] if f.final], f"target {tid}: {names}"

    def close(self) -> None:
        self._sub.undeclare()


async def until(
    cond: Callable[[], bool], timeout_s: float = 10.0, what: str | Callable[[], str] = ""
) -> None:
    """Wait for a condition (synchronisation with a deadline, not a timing assertion);
    ``what`` (or what it returns, evaluated at the timeout) says what was awaited."""
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            text = what() if callable(what) else what
            raise AssertionError(f"timed out waiting for {text or cond}")
        await asyncio.sleep(0.002)


@contextlib.asynccontextmanager
async def running_gateway(
    config: GatewayConfig, session_a: zenoh.Session, session_b: zenoh.Session, pmap: PlcMap
) -> AsyncIterator[Gateway]:
    """Run a gateway until the block ends; returns once its PLC link, clock sync and Zenoh
    subscription work (a probe message is rejected; counters are then reset)."""
    gw = Gateway(config, session_a, pmap=pmap)
    task = asyncio.create_task(gw.run())
    pub = session_b.declare_publisher(m.key_targets(config.unit))
    try:
        await until(lambda: gw.ready.is_set() or task.done(), 10, "PLC link")
        await until(lambda: gw.clock_estimate().valid or task.done(), 10, "valid clock sync")
        while gw.counters.rejected == 0 and not task.done():
            pub.put(b"probe")
            await asyncio.sleep(0.01)
        if task.done():
            task.result()
        gw.counters.received = gw.counters.rejected = 0
        yield gw
    finally:
        pub.undeclare()
        gw.stop()
        with contextlib.suppress(asyncio.CancelledError):
            await task


@dataclass
class FakeRig:
    """A gateway of its own unit on a fake PLC, with the unit's fate log and target publisher."""

    plc: FakePlc
    unit: str
    gw: Gateway
    fates: FateLog
    pub: Any  # zenoh.Publisher of the unit's targets, on session B


async def fates_heard(session_a: zenoh.Session, unit: str) -> None:
    """Wait until a fate published on ``session_a`` (the gateway's) reaches the fate log's
    subscriber of ``unit`` (declared on the other session): before that, a fate is dropped."""
    probe = session_a.declare_publisher(m.key_fates(unit))
    try:
        await until(lambda: probe.matching_status.matching, 10, f"the fate log of {unit}")
    finally:
        probe.undeclare()


@contextlib.asynccontextmanager
async def fake_plc_rig(
    session_a: zenoh.Session, session_b: zenoh.Session, **gateway: object
) -> AsyncIterator[FakeRig]:
    """A fake PLC on a free port, a gateway of a new unit on it (``gateway``: its config's
    ``[gateway]`` keys), that unit's fate log and a publisher of its targets; all stopped when
    the block ends."""
    plc = FakePlc()
    port = await plc.start()
    unit = unique_unit()
    fates = FateLog(session_b, unit)
    try:
        await fates_heard(session_a, unit)
        config = make_config(unit, port, **gateway)
        async with running_gateway(config, session_a, session_b, plc.map) as gw:
            pub = session_b.declare_publisher(m.key_targets(unit))
            # a sample put before the gateway's subscriber is known to this session is dropped
            await until(lambda: pub.matching_status.matching, 10, "the gateway's subscriber")
            try:
                yield FakeRig(plc, unit, gw, fates, pub)
            finally:
                pub.undeclare()
    finally:
        fates.close()
        await plc.stop()


def target(
    unit: str,
    tid: int,
    t_fire_ns: int,
    seq: int,
    action: m.Action = m.Action.ADD,
    lst: m.TargetList = m.TargetList.SPRAY,
    lane: int = 3,
    duration_ms: int = 20,
) -> m.TargetMessage:
    return m.TargetMessage(
        id=tid,
        unit=unit,
        list=lst,
        lane=lane,
        t_fire_ns=t_fire_ns,
        duration_ms=duration_ms,
        action=action,
        x_mm=10.0,
        y_mm=-5.0,
        size_mm2=120.0,
        p_weed=0.9,
        seq=seq,
    )


_PMAP: list[PlcMap] = []


def softplc_map() -> PlcMap:
    """The real application's register map, parsed once per test session (about 1 s)."""
    if not _PMAP:
        from plc.sources import softplc_program

        _PMAP.append(PlcMap.from_st(softplc_program()))
    return _PMAP[0]


async def enter_auto(gw: Gateway, timeout_s: float = 15.0) -> None:
    """What the technician does: acknowledge the start-up fault, then ask for AUTO."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        await until(lambda: gw.clock_estimate().valid and gw.ready.is_set(), timeout_s, "clock")
        await gw.command("ack_fault", b"")
        reply = await gw.command("mode", b'{"mode": "auto"}')
        if reply.get("mode") == 1:
            await until(lambda: gw.plc_mode == 1, 5, "gateway sees AUTO")
            return
        await asyncio.sleep(0.1)
    raise AssertionError(f"PLC did not enter AUTO: {gw._status}")
