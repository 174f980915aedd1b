"""A gateway that starts (again) does not write ``ClockSyncValid = 0`` before its first estimate.

Before: the first heartbeat of every new gateway carried ClockSyncValid 0 (no estimate yet), and
a PLC in AUTO went to SAFE and cleared its lists at every gateway restart, although the previous
gateway's verdict and the fire times the PLC held were still right.
"""

from __future__ import annotations

import asyncio
import dataclasses
import time

import pytest
import zenoh

from gateway import status
from gateway.core import Gateway
from gateway.tests.conftest import make_config, running_gateway, unique_unit, until
from testkit.fake_plc import FakePlc


class RecordingPlc(FakePlc):
    """A fake PLC that records every value written to ClockSyncValid, with the PC time."""

    def __init__(self) -> None:
        super().__init__()
        self.cv_writes: list[tuple[int, int]] = []  # (time.monotonic_ns, value)

    def _pdu(self, pdu: bytes) -> bytes:
        fc = pdu[0]
        cv = self.map["ClockSyncValid"].address
        if fc in (6, 16, 23):
            if fc == 6:
                addr, vals = int.from_bytes(pdu[1:3]), [int.from_bytes(pdu[3:5])]
            else:
                off = 5 if fc == 16 else 5 + 4
                addr = int.from_bytes(pdu[off - 4 : off - 2])
                count = int.from_bytes(pdu[off - 2 : off])
                vals = [
                    int.from_bytes(pdu[off + 1 + 2 * i : off + 3 + 2 * i]) for i in range(count)
                ]
            if addr <= cv < addr + len(vals):
                self.cv_writes.append((time.monotonic_ns(), vals[cv - addr]))
        return super()._pdu(pdu)


def test_a_new_gateway_leaves_clock_sync_valid_until_its_first_estimate(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    a, b = zenoh_pair

    async def body() -> None:
        plc = RecordingPlc()
        port = await plc.start()
        plc.set("ClockSyncValid", 1)  # as the previous gateway left it
        try:
            config = make_config(unique_unit(), port)
            async with running_gateway(config, a, b, plc.map) as gw:
                await until(lambda: len(plc.cv_writes) > 0, 5, "a ClockSyncValid write")
                assert gw.counters.link_errors == 0
            values = [v for _, v in plc.cv_writes]
            assert values[0] == 1 and 0 not in values, values
        finally:
            await plc.stop()

    asyncio.run(body())


def test_without_an_estimate_the_warmup_ends_with_clock_sync_valid_0(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session], monkeypatch: pytest.MonkeyPatch
) -> None:
    a, _ = zenoh_pair
    monkeypatch.setattr(status, "CLOCK_WARMUP_S", 0.3)

    async def body() -> None:
        plc = RecordingPlc()
        port = await plc.start()
        plc.set("ClockSyncValid", 1)
        gw = Gateway(make_config(unique_unit(), port), a, pmap=plc.map)
        real = gw.clock.estimate
        gw.clock.estimate = lambda: dataclasses.replace(  # type: ignore[method-assign]
            real(), valid=False, reason="never good enough (test)"
        )
        t_start = time.monotonic_ns()
        task = asyncio.create_task(gw.run())
        try:
            await until(lambda: any(v == 0 for _, v in plc.cv_writes), 10, "ClockSyncValid 0")
            t_zero = next(t for t, v in plc.cv_writes if v == 0)
            assert t_zero - t_start >= 0.3e9  # not before the warm-up ended
            assert all(v == 0 for _, v in plc.cv_writes)  # and no 1 ever
            assert plc.get("HeartbeatIn") != 0  # the heartbeat went on meanwhile
        finally:
            gw.stop()
            await asyncio.wait([task], timeout=5)
            await plc.stop()

    asyncio.run(body())
