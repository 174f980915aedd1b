"""Benchmark of the HMI: status-to-browser latency and how many fates per second it absorbs.

    python -m bench.bench_hmi

The HMI server, a fake gateway on Zenoh (loopback) and a WebSocket client all run in this one
process, so the figures are for one Python process doing all three. ``main()`` returns the
figures in the format of ``bench/`` (name, value, unit, command, note).
"""

from __future__ import annotations

import asyncio
import json
import logging
import statistics
import time
from typing import Any

import aiohttp

from gateway.messages import Fate, FateMessage, encode, key_fates
from testkit.hmi_rig import rig

logger = logging.getLogger(__name__)

COMMAND = "python -m bench.bench_hmi"


async def _latency(n: int) -> list[float]:
    """Publish a status with a new marker, time until the browser's WebSocket has it (ms)."""
    out: list[float] = []
    async with rig(publish=False, min_push_interval_s=0.02) as r:
        assert r.gateway is not None
        async with r.http.ws_connect(f"{r.base}/ws") as ws:
            for k in range(n):
                await asyncio.sleep(0.05)  # pacing: one status per 50 ms, as a gateway sends
                with r.gateway.lock:
                    r.gateway.pending = [k, 0, 0]
                t0 = time.perf_counter()
                r.gateway.publish_status()
                while True:
                    msg = await ws.receive(timeout=10)
                    if msg.type != aiohttp.WSMsgType.TEXT:
                        raise RuntimeError(f"websocket closed: {msg.type}")
                    s = json.loads(msg.data)
                    if s["status"] and s["lists"][0]["pending"] == k:
                        out.append((time.perf_counter() - t0) * 1000.0)
                        break
    return out


async def _fates(n: int) -> tuple[float, int]:
    """Publish n fates as fast as possible; fates per second the HMI took, and how many."""
    async with rig(publish=False) as r:
        assert r.gateway is not None
        payloads = [
            encode(
                FateMessage(unit="unit1", id=k + 1, seq=k, fate=Fate.ACCEPTED, final=True, t_ns=k)
            )
            for k in range(n)
        ]
        # warm-up: the subscription must be known to the publisher before counting
        while r.server.view.fate_counts["accepted"] == 0:
            r.gateway.publish_raw(key_fates("unit1"), payloads[0])
            await asyncio.sleep(0.01)
        base = r.server.view.fate_counts["accepted"]
        t0 = time.perf_counter()
        gw = r.gateway
        publisher = asyncio.create_task(
            asyncio.to_thread(lambda: [gw.publish_raw(key_fates("unit1"), p) for p in payloads])
        )
        # count until all arrived, or nothing new for 1 s (Zenoh may drop under overload)
        got, t_last = 0, t0
        while got < n and (time.perf_counter() - t_last < 1.0 or not publisher.done()):
            await asyncio.sleep(0.002)
            now_got = r.server.view.fate_counts["accepted"] - base
            if now_got != got:
                got, t_last = now_got, time.perf_counter()
        await publisher
        return got / (t_last - t0), got


async def _paced_fates(rate_per_s: int, seconds: float) -> tuple[int, int]:
    """Publish fates at a steady rate (chunks every 10 ms); (published, received)."""
    async with rig(publish=False) as r:
        gw = r.gateway
        assert gw is not None
        n = int(rate_per_s * seconds)
        payloads = [
            encode(
                FateMessage(unit="unit1", id=k + 1, seq=k, fate=Fate.ACCEPTED, final=True, t_ns=k)
            )
            for k in range(n + 1)
        ]
        while r.server.view.fate_counts["accepted"] == 0:
            gw.publish_raw(key_fates("unit1"), payloads[-1])
            await asyncio.sleep(0.01)
        base = r.server.view.fate_counts["accepted"]
        chunk = max(1, rate_per_s // 100)

        def publish() -> None:
            t_next = time.perf_counter()
            for i in range(0, n, chunk):
                for p in payloads[i : i + chunk]:
                    gw.publish_raw(key_fates("unit1"), p)
                t_next += 0.01
                time.sleep(max(0.0, t_next - time.perf_counter()))

        await asyncio.to_thread(publish)
        got, t_last = 0, time.perf_counter()
        while got < n and time.perf_counter() - t_last < 1.0:
            await asyncio.sleep(0.01)
            now_got = r.server.view.fate_counts["accepted"] - base
            if now_got != got:
                got, t_last = now_got, time.perf_counter()
        return n, got


def main() -> list[dict[str, Any]]:
    lat = asyncio.run(_latency(200))
    rate, got = asyncio.run(_fates(20000))
    sent, received = asyncio.run(_paced_fates(3000, 3.0))
    lat.sort()
    p99 = lat[int(0.99 * (len(lat) - 1))]
    return [
        {
            "name": "hmi status to browser p50",
            "value": round(statistics.median(lat), 2),
            "unit": "ms",
            "command": COMMAND,
            "note": f"{len(lat)} statuses 50 ms apart; HMI, fake gateway and client in one process",
        },
        {
            "name": "hmi status to browser p99",
            "value": round(p99, 2),
            "unit": "ms",
            "command": COMMAND,
            "note": f"{len(lat)} statuses",
        },
        {
            "name": "hmi fates absorbed",
            "value": round(rate),
            "unit": "fates/s",
            "command": COMMAND,
            "note": f"{got} of 20000 fates received and counted (burst at full speed)",
        },
        {
            "name": "hmi fates lost at 3000/s",
            "value": sent - received,
            "unit": "fates",
            "command": COMMAND,
            "note": f"{received} of {sent} received, steady 3000 fates/s for 3 s",
        },
    ]


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    for row in main():
        logger.warning("%s: %s %s (%s)", row["name"], row["value"], row["unit"], row["note"])
