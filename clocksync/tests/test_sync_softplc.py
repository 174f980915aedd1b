"""Clock accuracy against the real soft PLC on the wall clock: 1 ms scan, an offset, 50 ppm
drift, the true PLC clock known from the PLC process (CLOCK_MONOTONIC is shared). The issue's
aim (median 50 us, p99 250 us) is measured by bench/bench_clocksync.py; here the assertions are
what holds on a loaded 2-core machine: every estimate within the uncertainty it claims, the error
well under a scan, a degraded link judged not good enough, and the command line works."""

from __future__ import annotations

import asyncio
import json
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator

import pytest

from clocksync import ClockSync, ClockSyncConfig
from clocksync.__main__ import main, parse_args
from gateway.tests.conftest import softplc_map
from plclink.link import ModbusTarget, PlcLink
from testkit.links import DelayProxy
from testkit.softplc import SoftPlcProcess

OFFSET_US = -123_456_789
DRIFT_PPM = 50.0


@pytest.fixture(scope="module")
def softplc() -> Iterator[SoftPlcProcess]:
    with SoftPlcProcess(clock_offset_us=OFFSET_US, clock_drift_ppm=DRIFT_PPM) as plc:
        yield plc


@pytest.mark.process
def test_accuracy_claimed_uncertainty_and_degraded_link(softplc: SoftPlcProcess) -> None:
    pmap = softplc_map()

    async def body(plc: SoftPlcProcess) -> None:
        link = PlcLink(ModbusTarget(port=plc.port))
        assert await link.connect()
        cs = ClockSync(link, pmap, ClockSyncConfig())
        errs: list[float] = []
        covered = 0
        t_end = time.monotonic() + 4.0
        while time.monotonic() < t_end:
            est = await cs.step_once()
            if est.valid and cs.exchanges > 30:
                ahead = time.monotonic_ns() + 500_000_000  # a target half a second ahead
                err = est.to_plc_us(ahead) - plc.true_plc_us(ahead)
                errs.append(abs(err))
                covered += abs(err) <= est.uncertainty_at(ahead)
            await asyncio.sleep(0.01)
        await link.close()
        assert len(errs) > 50
        assert covered >= 0.95 * len(errs), (
            f"only {covered}/{len(errs)} within the claimed uncertainty"
        )
        assert statistics.median(errs) < 250  # a quarter of the scan (bench: the real figures)
        assert max(errs) < 1000
        assert abs(est.drift_ppm - DRIFT_PPM) < 60

        # the same PLC behind a link with 1-7 ms of delay: not good enough to fire
        proxy = DelayProxy(plc.port, delay_s=0.001, jitter_s=0.006)
        pport = await proxy.start()
        slow = PlcLink(ModbusTarget(port=pport, timeout_s=1.0))
        assert await slow.connect()
        cs2 = ClockSync(slow, pmap, ClockSyncConfig())
        for _ in range(40):
            est2 = await cs2.step_once()
        assert not est2.valid and "uncertainty" in est2.reason, est2
        await slow.close()
        await proxy.stop()

    asyncio.run(body(softplc))


@pytest.mark.process
def test_command_line_prints_offset_drift_uncertainty(
    softplc: SoftPlcProcess, capsys: pytest.CaptureFixture[str]
) -> None:
    plc = softplc
    out = subprocess.run(
        [sys.executable, "-m", "clocksync", "--modbus", f"127.0.0.1:{plc.port}", "--duration", "2",
         "--json"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    t_done = time.monotonic_ns()
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    assert res["valid"] is True and res["exchanges"] > 20
    # offset = PLC - PC at the end of the run; the truth at the moment it printed
    true_offset = plc.true_plc_us(t_done) - t_done / 1000
    # the human form, in this process
    cli = parse_args(["--modbus", f"127.0.0.1:{plc.port}", "--duration", "0.5"])
    assert main(cli) in (0, 1)
    human = capsys.readouterr().out
    assert "offset" in human and "drift" in human and "uncertainty" in human
    # offset(t) = PLC(t) - t moves at 50 us/s only: when it was printed hardly matters
    assert abs(res["offset_us"] - true_offset) < 1000
    assert abs(res["drift_ppm"] - DRIFT_PPM) < 100
    assert res["uncertainty_us"] < 1000
    helped = subprocess.run(
        [sys.executable, "-m", "clocksync", "--help"], capture_output=True, text=True
    )
    assert helped.returncode == 0 and "--modbus" in helped.stdout
