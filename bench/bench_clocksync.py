"""Clocksync benchmark: error of the PLC clock estimate against the soft PLC on the wall clock
(1 ms scan, real application, an offset and 50 ppm drift), the truth known exactly from the PLC
process (CLOCK_MONOTONIC is shared by every process; the runtime's clock is
offset + (1 + drift) * time).

The error is that of converting a PC time half a second ahead (as a target is), evaluated after
every exchange once the estimate is good. Also: the uncertainty clocksync claims, how often the
error is inside it, and the verdict through a degraded link (1-7 ms delay).

Run alone with ``.venv/bin/python -m bench.bench_clocksync``; ``make bench`` calls ``main()``.
"""

from __future__ import annotations

import asyncio
import logging
import statistics
import sys
import time

from clocksync import ClockSync, ClockSyncConfig
from plc.sources import softplc_program
from plclink.link import ModbusTarget, PlcLink
from plclink.plcmap import PlcMap
from testkit.links import DelayProxy
from testkit.softplc import SoftPlcProcess

logger = logging.getLogger(__name__)

COMMAND = ".venv/bin/python -m bench.bench_clocksync"
OFFSET_US = 1_000_000_000
DRIFT_PPM = 50.0
DURATION_S = 20.0
PERIOD_S = 0.02
AHEAD_NS = 500_000_000


async def _measure(plc: SoftPlcProcess, pmap: PlcMap) -> dict:
    link = PlcLink(ModbusTarget(port=plc.port))
    if not await link.connect():
        raise RuntimeError("cannot connect to the soft PLC")
    cs = ClockSync(link, pmap, ClockSyncConfig())
    errs: list[float] = []
    uncs: list[float] = []
    covered = 0
    t_first_valid = None
    t0 = time.monotonic()
    while time.monotonic() < t0 + DURATION_S:
        est = await cs.step_once()
        if est.valid:
            t_first_valid = t_first_valid or time.monotonic() - t0
            ahead = time.monotonic_ns() + AHEAD_NS
            err = est.to_plc_us(ahead) - plc.true_plc_us(ahead)
            unc = est.uncertainty_at(ahead)
            errs.append(err)
            uncs.append(unc)
            covered += abs(err) <= unc
        await asyncio.sleep(PERIOD_S)
    await link.close()
    # degraded link: the same PLC behind 1-7 ms of delay
    proxy = DelayProxy(plc.port, delay_s=0.001, jitter_s=0.006)
    pport = await proxy.start()
    slow = PlcLink(ModbusTarget(port=pport, timeout_s=1.0))
    await slow.connect()
    cs2 = ClockSync(slow, pmap, ClockSyncConfig())
    valid_degraded = 0
    n_degraded = 100
    for _ in range(n_degraded):
        valid_degraded += (await cs2.step_once()).valid
    est2 = cs2.estimate()
    await slow.close()
    await proxy.stop()
    abs_errs = sorted(abs(e) for e in errs)
    q = statistics.quantiles(abs_errs, n=100)
    return {
        "n": len(errs),
        "median_abs_us": statistics.median(abs_errs),
        "p99_abs_us": q[98],
        "max_abs_us": abs_errs[-1],
        "median_signed_us": statistics.median(errs),
        "median_unc_us": statistics.median(uncs),
        "covered": covered / len(errs),
        "drift_ppm": est.drift_ppm,
        "t_first_valid_s": t_first_valid,
        "exchanges": cs.exchanges,
        "degraded_valid_fraction": valid_degraded / n_degraded,
        "degraded_unc_us": est2.uncertainty_us,
    }


def main() -> list[dict]:
    pmap = PlcMap.from_st(softplc_program())
    with SoftPlcProcess(clock_offset_us=OFFSET_US, clock_drift_ppm=DRIFT_PPM) as plc:
        r = asyncio.run(_measure(plc, pmap))
    logger.info("clocksync: %s", r)
    base = f"soft PLC 1 ms scan, offset {OFFSET_US} us, drift {DRIFT_PPM} ppm, {DURATION_S:.0f} s"
    return [
        {"name": "clock error median |e|", "value": round(r["median_abs_us"], 1), "unit": "us",
         "command": COMMAND,
         "note": f"{base}; {r['n']} estimates 0.5 s ahead; signed median {r['median_signed_us']:.1f} us"},
        {"name": "clock error p99 |e|", "value": round(r["p99_abs_us"], 1), "unit": "us",
         "command": COMMAND, "note": f"max {r['max_abs_us']:.1f} us"},
        {"name": "claimed uncertainty (median)", "value": round(r["median_unc_us"], 1), "unit": "us",
         "command": COMMAND,
         "note": f"error within it in {100 * r['covered']:.1f} % of estimates; bound 1000 us"},
        {"name": "drift estimate", "value": round(r["drift_ppm"], 2), "unit": "ppm", "command": COMMAND,
         "note": f"true {DRIFT_PPM} ppm; {r['exchanges']} exchanges; good after {r['t_first_valid_s']:.2f} s"},
        {"name": "verdict good through a 1-7 ms jittery link", "value": round(100 * r["degraded_valid_fraction"], 1),
         "unit": "% of exchanges", "command": COMMAND,
         "note": f"uncertainty there {r['degraded_unc_us']:.0f} us: not good enough to fire"},
    ]  # fmt: skip


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO)
    for fig in main():
        sys.stdout.write(f"{fig['name']}: {fig['value']} {fig['unit']}  ({fig['note']})\n")
