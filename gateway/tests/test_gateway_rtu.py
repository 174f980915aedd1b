"""The same gateway over Modbus RTU: a socat pseudo-terminal pair, the fake PLC on one end.
Lost answers are retried without double entries and a restart is detected, as over TCP."""

from __future__ import annotations

import asyncio
import dataclasses
import shutil
import time
from pathlib import Path

import pytest
import zenoh

from gateway import messages as m
from gateway.tests.conftest import FateLog, make_config, running_gateway, target, unique_unit, until
from plclink.link import ModbusTarget
from testkit.fake_plc import FakePlc
from testkit.links import SocatPair

pytestmark = pytest.mark.skipif(
    shutil.which("socat") is None, reason="socat not installed (make apt-test-deps)"
)
S = 1_000_000_000


@pytest.mark.process
def test_rtu_path_retries_and_restart(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session], tmp_path: Path
) -> None:
    a, b = zenoh_pair
    pair = SocatPair(str(tmp_path))

    async def body() -> None:
        plc = FakePlc(clock_offset_us=3_000_000, clock_drift_ppm=50)
        await plc.start()  # TCP side unused; the scan loop runs
        plc.start_rtu(pair.b)
        unit = unique_unit("rtu")
        cfg = make_config(unit, 0)
        cfg = dataclasses.replace(
            cfg, modbus=ModbusTarget(kind="rtu", device=pair.a, baudrate=115200, timeout_s=0.2)
        )
        fates = FateLog(b, unit)
        async with running_gateway(cfg, a, b, plc.map) as gw:
            pub = b.declare_publisher(m.key_targets(unit))
            t0 = time.monotonic_ns() + 4 * S
            plc.lose_answers = 2
            for i in range(24):
                pub.put(m.encode(target(unit, 7000 + i, t0 + i * 1_000_000, seq=i)))
            await until(
                lambda: len(fates.ids_with(m.Fate.ACCEPTED)) == 24, 15, "24 accepted over RTU"
            )
            assert set(plc.lists[2]) == {7000 + i for i in range(24)}
            assert all(n == 1 for n in plc.stats.accepted.values())
            assert gw.counters.link_errors >= 1
            for i in range(24):
                msg = target(unit, 7000 + i, t0 + i * 1_000_000, seq=i)
                unc = gw.clock_estimate().uncertainty_at(msg.t_fire_ns)
                assert abs(plc.lists[2][msg.id].fire_us - plc.plc_clock_us(msg.t_fire_ns)) <= max(
                    unc, 200
                )
            plc.restart()
            await until(lambda: gw.counters.plc_restarts == 1, 5, "restart detected over RTU")
            await until(lambda: set(plc.lists[2]) == {7000 + i for i in range(24)}, 10, "resent")
            pub.undeclare()
        fates.close()
        plc.stop_rtu()
        await plc.stop()

    try:
        asyncio.run(body())
    finally:
        pair.close()
