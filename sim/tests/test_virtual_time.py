"""The virtual-time pieces: the event loop, the in-process bus, the soft PLC and its Modbus link."""

from __future__ import annotations

import asyncio

import pytest

from plclink.pc_clock import now_ns
from sim.inproc_bus import InprocBus, key_matches
from sim.virtual_loop import VirtualTimeLimit, VirtualTimeLoop, VirtualTimeStuck, run

MS = 1_000_000


def test_timers_fire_at_their_exact_virtual_nanosecond() -> None:
    async def body() -> list[int]:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualTimeLoop)
        seen: list[int] = []
        t0 = now_ns()
        for k in (3, 1, 2):
            loop.call_at((t0 + k * MS + 7) / 1e9, lambda: seen.append(now_ns()))
        await asyncio.sleep(0.010)
        seen.append(now_ns())
        with pytest.raises(TimeoutError):
            async with asyncio.timeout(3600.0):  # an hour of virtual time: no wall time
                await asyncio.Event().wait()
        seen.append(now_ns())
        return [t - t0 for t in seen]

    assert run(body(), start_ns=123_456_789_000) == [
        1 * MS + 7,
        2 * MS + 7,
        3 * MS + 7,
        10 * MS,
        3600_000 * MS + 10 * MS,
    ]


def test_pc_clock_is_the_loop_clock() -> None:
    async def body() -> tuple[int, float]:
        await asyncio.sleep(0.25)
        return now_ns(), asyncio.get_running_loop().time()

    assert run(body(), start_ns=5 * 10**9) == (5_250_000_000, 5.25)


def test_a_wait_nothing_can_end_is_an_error_not_a_hang() -> None:
    async def stuck() -> None:
        await asyncio.Event().wait()

    with pytest.raises(VirtualTimeStuck, match="nothing is ready"):
        run(stuck())

    async def endless() -> None:
        while True:
            await asyncio.sleep(1.0)

    with pytest.raises(VirtualTimeLimit):
        run(endless(), limit_ns=10 * 10**9)


def test_key_expressions() -> None:
    assert key_matches("weeder/unit1/targets", "weeder/unit1/targets")
    assert not key_matches("weeder/unit1/targets", "weeder/unit2/targets")
    assert key_matches("weeder/*/status", "weeder/u7/status")
    assert key_matches("weeder/unit1/cmd/**", "weeder/unit1/cmd/mode")
    assert key_matches("weeder/**", "weeder/a/b/c")
    assert not key_matches("weeder/*/status", "weeder/a/b/status")


def test_bus_delivers_in_order_after_its_latency() -> None:
    async def body() -> list[tuple[int, str, bytes]]:
        bus = InprocBus(latency_s=250e-6)
        got: list[tuple[int, str, bytes]] = []
        t0 = now_ns()
        bus.declare_subscriber(
            "a/*", lambda s: got.append((now_ns() - t0, s.key_expr, s.payload.to_bytes()))
        )
        other = bus.declare_subscriber("b", lambda s: got.append((-1, "b", b"")))
        other.undeclare()
        pub = bus.declare_publisher("a/x", congestion_control=None)
        for k in range(5):  # five puts at one instant: delivered in order
            pub.put(bytes([k]))
        bus.put("b", b"nobody")
        await asyncio.sleep(0.001)
        bus.put("a/y", "text")
        await asyncio.sleep(0.001)
        bus.close()
        return got

    got = run(body())
    assert got == [(250_000, "a/x", bytes([k])) for k in range(5)] + [(1_250_000, "a/y", b"text")]


@pytest.fixture(scope="module")
def st_sources() -> list:
    from demo.closed_loop import ST_SOURCES

    return ST_SOURCES


def test_soft_plc_scans_on_the_loop_clock_and_serves_modbus_in_process(st_sources) -> None:
    """The real application: one scan per ms exactly, PLC clock = offset + (1 + drift) * t,
    requests through PlcLink answered a round trip later by the soft PLC's PduHandler."""
    from plclink.link import LinkError, PlcLink
    from plclink.plcmap import PlcMap, words_to_int
    from sim.virtual_plc import VirtualSoftPlc

    pmap = PlcMap.from_st([str(p) for p in st_sources])
    offset_us, drift_ppm = 7_000_000_000, 100.0

    async def body() -> dict:
        plc = VirtualSoftPlc(st_sources, clock_offset_us=offset_us, clock_drift_ppm=drift_ppm)
        task = asyncio.create_task(plc.run())
        link = PlcLink(plc.target(latency_s=200e-6))
        assert await link.connect()
        await asyncio.sleep(0.0995)  # 100 scans (at 0, 1, ..., 99 ms), between two scans
        scans = plc.scans
        reg = pmap["PlcClockUs"]
        words, t_send, t_answer = await link.read_timed(reg.address, reg.words)
        plc_us = words_to_int(words, True)
        await link.write(pmap["HeartbeatIn"].address, [4242])
        back = await link.read(pmap["HeartbeatIn"].address, 1)
        with pytest.raises(LinkError):  # an exception answer (count > 125): connection closed
            await link.read(0, 126)
        assert not link.connected
        task.cancel()
        return {"scans": scans, "rtt": t_answer - t_send, "plc_us": plc_us, "back": back}

    r = run(body())
    assert r["scans"] == 100
    assert r["rtt"] == 200_000  # ns, exactly
    # the request arrived at 99.6 ms: the PLC clock latched by the scan at 99 ms
    assert r["plc_us"] == offset_us + 99_000 + round(99_000 * drift_ppm * 1e-6)
    assert r["back"] == [4242]
