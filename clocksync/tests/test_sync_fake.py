"""ClockSync's exchange against the fake PLC (1 ms scan, offset, 50 ppm drift): estimate within
its claimed uncertainty on a clean link, 'not good enough to fire' through a jittery link, and a
restart detected as a step."""

from __future__ import annotations

import asyncio
import time

from clocksync import ClockSync, ClockSyncConfig, EstimatorConfig
from plclink.link import ModbusTarget, PlcLink
from testkit.fake_plc import FakePlc
from testkit.links import DelayProxy


async def _sync_for(cs: ClockSync, n: int, period_s: float = 0.005) -> None:
    for _ in range(n):
        await cs.step_once()
        await asyncio.sleep(period_s)


def test_clean_link_valid_and_accurate() -> None:
    async def body() -> None:
        plc = FakePlc(clock_offset_us=987_654_321, clock_drift_ppm=50)
        port = await plc.start()
        link = PlcLink(ModbusTarget(port=port))
        assert await link.connect()
        cs = ClockSync(link, plc.map, ClockSyncConfig(subtract_scan_time=False))
        await _sync_for(cs, 80)
        now = time.monotonic_ns()
        est = cs.estimate(now)
        assert est.valid, est.reason
        err = est.to_plc_us(now) - plc.plc_clock_us(now)
        assert abs(err) <= est.uncertainty_at(now)
        # exchanges bracket the scan boundary far tighter than the 1 ms scan
        assert est.uncertainty_us < 500
        await link.close()
        await plc.stop()

    asyncio.run(body())


def test_degraded_link_is_not_good_enough() -> None:
    async def body() -> None:
        plc = FakePlc(clock_offset_us=5_000, clock_drift_ppm=50)
        port = await plc.start()
        proxy = DelayProxy(port, delay_s=0.001, jitter_s=0.006)
        pport = await proxy.start()
        link = PlcLink(ModbusTarget(port=pport, timeout_s=1.0))
        assert await link.connect()
        cs = ClockSync(link, plc.map, ClockSyncConfig(estimator=EstimatorConfig(bound_us=500)))
        await _sync_for(cs, 40, 0.002)
        est = cs.estimate()
        assert cs.exchanges >= 20
        assert not est.valid and "uncertainty" in est.reason
        await link.close()
        await proxy.stop()
        await plc.stop()

    asyncio.run(body())


def test_restart_is_a_step_and_reconverges() -> None:
    async def body() -> None:
        plc = FakePlc(clock_offset_us=50_000_000)
        port = await plc.start()
        link = PlcLink(ModbusTarget(port=port))
        assert await link.connect()
        steps: list[int] = []
        cs = ClockSync(link, plc.map, on_step=lambda: steps.append(1))
        await _sync_for(cs, 40)
        assert cs.estimate().valid
        plc.restart()  # the clock restarts at its offset; the connection is dropped
        assert await link.connect()
        await _sync_for(cs, 40)
        assert steps == [1]
        now = time.monotonic_ns()
        est = cs.estimate(now)
        assert est.valid and abs(est.to_plc_us(now) - plc.plc_clock_us(now)) <= est.uncertainty_at(
            now
        )
        await link.close()
        await plc.stop()

    asyncio.run(body())
