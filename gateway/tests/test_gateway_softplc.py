"""The gateway against the real soft PLC running the real PLC application (1 ms scan, wall
clock, its own process): Zenoh targets land in the PLC's list and fire at their time; the PLC is
killed and restarted mid-run; the same over Modbus RTU on a socat pseudo-terminal pair."""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import shutil
import time
from pathlib import Path

import pytest
import zenoh

from gateway import messages as m
from gateway.tests.conftest import (
    FateLog,
    enter_auto,
    make_config,
    running_gateway,
    softplc_map,
    target,
    unique_unit,
    until,
)
from plclink.link import ModbusTarget
from testkit.links import SocatPair
from testkit.softplc import SoftPlcProcess

S = 1_000_000_000
OFFSET_US = 3_000_000_000
DRIFT_PPM = 50.0


def accepted_count(fates: FateLog, tid: int) -> int:
    return fates.of(tid).count(m.Fate.ACCEPTED)


TIMING = {"CylExtendMs": [55, 57], "CylRetractMs": [41, 42], "NozzleMinOffMs": [23]}


def timing_in_plc(plc: SoftPlcProcess) -> dict[str, list[int]]:
    return {
        name: [int(plc.get(f"{name}[{i}]" if len(v) > 1 else name)) for i in range(len(v))]
        for name, v in TIMING.items()
    }


@pytest.mark.process
def test_targets_fire_on_time_and_plc_killed_and_restarted(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    """... and the actuator timing of the unit file is in the PLC, also after its restart."""
    a, b = zenoh_pair
    pmap = softplc_map()
    plc = SoftPlcProcess(clock_offset_us=OFFSET_US, clock_drift_ppm=DRIFT_PPM)
    port = plc.port

    async def body() -> None:
        nonlocal plc
        unit = unique_unit("soft")
        fates = FateLog(b, unit)
        cfg = dataclasses.replace(make_config(unit, port), actuator_timing_ms=TIMING)
        async with running_gateway(cfg, a, b, pmap) as gw:
            await enter_auto(gw)
            assert timing_in_plc(plc) == TIMING
            pub = b.declare_publisher(m.key_targets(unit))
            now = time.monotonic_ns()
            soon = [
                target(unit, 100 + i, now + S + i * 30_000_000, seq=i, lane=i % 9) for i in range(6)
            ]
            later = [
                target(unit, 200 + i, now + 12 * S + i * 30_000_000, seq=10 + i, lane=i % 9)
                for i in range(6)
            ]
            for msg in soon + later:
                pub.put(m.encode(msg))
            await until(
                lambda: all(accepted_count(fates, x.id) == 1 for x in soon + later),
                10,
                "all accepted",
            )
            st = await gw.read_status()
            assert st["pending_count"][2] == 12

            # the soon ones fire, at their time: the PLC's LastFireUs of the last one fired, mapped
            # back to the PC clock through the known truth, is within a few scans of its
            # t_fire_ns. (On a loaded machine a scan can overrun the PLC's 3 ms fire tolerance:
            # the PLC then counts the target MISSED. Either way the PLC resolved it.)
            def spray(key: str) -> int:
                return int(gw._status.get("list_counters", {}).get("spray", {}).get(key, 0))

            await until(
                lambda: spray("fired") + spray("missed") == 6 and spray("fired") >= 1,
                10,
                lambda: f"soon targets resolved; fates {fates.fates}; {gw._status}",
            )
            st = await gw.read_status()  # the HMI's view: valve coils and shots per actuator
            assert len(st["outputs"]) == 27 and len(st["shot_count"]) == 27
            assert sum(st["shot_count"][18:]) == st["list_counters"]["spray"]["fired"]
            last_id = plc.get("LastFireId[2]")
            last_us = plc.get("LastFireUs[2]")
            fired = next(x for x in soon if x.id == last_id)
            k = 1 + DRIFT_PPM * 1e-6
            fired_pc_ns = fired.t_fire_ns + (last_us - plc.true_plc_us(fired.t_fire_ns)) / k * 1000
            assert abs(fired_pc_ns - fired.t_fire_ns) < 20_000_000  # 20 ms on a loaded 2-core box
            # kill the PLC (no goodbye) and start a new one on the same port: memory 0, clock anew
            plc.kill()
            await until(lambda: not gw.ready.is_set(), 5, "link loss noticed")
            plc = await asyncio.get_running_loop().run_in_executor(
                None,
                lambda: SoftPlcProcess(
                    clock_offset_us=OFFSET_US, clock_drift_ppm=DRIFT_PPM, port=port
                ),
            )
            await until(lambda: gw.counters.plc_restarts == 1, 15, "restart detected")
            await until(
                lambda: fates.ids_with(m.Fate.RESENT) == {x.id for x in later}, 5, "resent fates"
            )
            await enter_auto(gw)
            assert timing_in_plc(plc) == TIMING  # written again to the new PLC
            await until(
                lambda: all(accepted_count(fates, x.id) == 2 for x in later), 10, "later resent"
            )
            st = await gw.read_status()
            assert st["pending_count"][2] == 6  # only the future ones: nothing fires twice
            assert all(accepted_count(fates, x.id) == 1 for x in soon)
            assert st["list_counters"]["spray"]["accepted"] == 6
            pub.undeclare()
        fates.close()

    try:
        asyncio.run(body())
    finally:
        plc.close()


@pytest.mark.process
def test_fired_missed_and_cleared_fates_from_the_soft_plc(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    """The real application reports how each target left its list (its outcome ring) and the
    gateway makes it the target's final fate: fired (timed by the PLC's clock, converted), missed
    (its time came while the PLC was in MANUAL: it cannot fire), cleared (the machine disabled:
    SAFE). The fates agree with the PLC's own counters; no target gets two outcomes."""
    a, b = zenoh_pair
    pmap = softplc_map()
    plc = SoftPlcProcess(clock_offset_us=OFFSET_US, clock_drift_ppm=DRIFT_PPM)

    async def body() -> None:
        unit = unique_unit("outc")
        fates = FateLog(b, unit)
        async with running_gateway(make_config(unit, plc.port), a, b, pmap) as gw:
            await enter_auto(gw)
            pub = b.declare_publisher(m.key_targets(unit))

            def spray(key: str) -> int:
                return int(gw._status.get("list_counters", {}).get("spray", {}).get(key, 0))

            def front(key: str) -> int:
                return int(gw._status.get("list_counters", {}).get("front_stamp", {}).get(key, 0))

            now = time.monotonic_ns()
            soon = [
                target(unit, 800 + i, now + S + i * 30_000_000, seq=i, lane=i % 9) for i in range(6)
            ]
            for msg in soon:
                pub.put(m.encode(msg))
            ended = m.PLC_OUTCOMES

            def resolved(ids: list[m.TargetMessage]) -> bool:
                return all(any(f in ended for f in fates.of(x.id)) for x in ids)

            await until(lambda: resolved(soon), 10, lambda: f"soon resolved; {fates.fates}")
            # the PLC's counters say the same (a scan overrun beyond the 3 ms fire tolerance on
            # a loaded machine makes the PLC miss a target: then it is reported missed)
            await until(lambda: spray("fired") + spray("missed") == 6, 5, lambda: f"{gw._status}")
            fired = fates.ids_with(m.Fate.FIRED) & {x.id for x in soon}
            missed = fates.ids_with(m.Fate.MISSED) & {x.id for x in soon}
            assert len(fired) == spray("fired") >= 1 and len(missed) == spray("missed")
            for msg in soon:
                if msg.id in fired:
                    (fm,) = [f for f in fates.of_id(msg.id) if f.fate == m.Fate.FIRED]
                    assert fm.final and fm.plc_code == 1
                    # no lead time: the PLC fired within a scan or two of t_fire_ns; t_ns is
                    # its clock at that scan through the gateway's clock estimate
                    assert abs(fm.t_ns - msg.t_fire_ns) < 20_000_000
            # MANUAL: targets already in the list cannot fire; at their time they are MISSED
            now = time.monotonic_ns()
            due = [
                target(unit, 850 + i, now + S + i * 10_000_000, seq=i, lst=m.TargetList.FRONT_STAMP,
                       lane=i)
                for i in range(3)
            ]  # fmt: skip
            far = [target(unit, 870 + i, now + 25 * S, seq=i, lane=i) for i in range(2)]
            for msg in due + far:
                pub.put(m.encode(msg))
            await until(
                lambda: all(accepted_count(fates, x.id) == 1 for x in due + far), 10, "accepted"
            )
            reply = await gw.command("mode", b'{"mode": "manual"}')
            assert reply["mode"] == 2
            await until(
                lambda: fates.ids_with(m.Fate.MISSED) >= {x.id for x in due},
                10,
                lambda: f"missed in MANUAL; {fates.fates}",
            )
            await until(lambda: front("missed") == 3, 5, lambda: f"{gw._status}")
            assert front("fired") == 0
            for msg in due:
                (fm,) = [f for f in fates.of_id(msg.id) if f.fate == m.Fate.MISSED]
                assert fm.final and fm.plc_code == 2 and "front_stamp" in fm.detail
                # given up FireToleranceUs (3 ms) after its time, in the first scan past it
                assert 0 < fm.t_ns - msg.t_fire_ns < 20_000_000
            # the machine disabled: fault, SAFE, the lists cleared: each far one CLEARED by id
            plc.force("MachineEnable", False)
            await until(
                lambda: fates.ids_with(m.Fate.CLEARED) >= {x.id for x in far}, 10, "cleared"
            )
            for msg in far:
                (fm,) = [f for f in fates.of_id(msg.id) if f.fate == m.Fate.CLEARED]
                assert fm.plc_code == 3
            assert gw.counters.outcomes_lost == 0
            assert not gw.targets
            pub.undeclare()
        fates.assert_one_outcome()
        fates.close()

    try:
        asyncio.run(body())
    finally:
        plc.close()


@pytest.mark.process
@pytest.mark.skipif(
    shutil.which("socat") is None, reason="socat not installed (make apt-test-deps)"
)
def test_rtu_against_the_soft_plc(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session], tmp_path: Path
) -> None:
    a, b = zenoh_pair
    pmap = softplc_map()
    pair = SocatPair(str(tmp_path))
    plc = SoftPlcProcess(
        clock_offset_us=OFFSET_US, clock_drift_ppm=DRIFT_PPM, rtu=pair.b, tcp=False
    )

    async def body() -> None:
        unit = unique_unit("softrtu")
        cfg = dataclasses.replace(
            make_config(unit, 0),
            modbus=ModbusTarget(kind="rtu", device=pair.a, baudrate=115200, timeout_s=0.3),
        )
        fates = FateLog(b, unit)
        async with running_gateway(cfg, a, b, pmap) as gw:
            await enter_auto(gw)
            pub = b.declare_publisher(m.key_targets(unit))
            now = time.monotonic_ns()
            msgs = [
                target(unit, 300 + i, now + 10 * S + i * 30_000_000, seq=i, lane=i % 9)
                for i in range(15)
            ]
            for msg in msgs:
                pub.put(m.encode(msg))
            await until(lambda: len(fates.ids_with(m.Fate.ACCEPTED)) == 15, 15, "accepted over RTU")
            st = await gw.read_status()
            assert st["pending_count"][2] == 15 and st["list_counters"]["spray"]["accepted"] == 15
            assert gw.counters.batches >= 2  # 15 records: at least two mailbox writes
            pub.undeclare()
        fates.close()

    try:
        asyncio.run(body())
    finally:
        plc.close()
        pair.close()


@pytest.mark.process
def test_python_m_gateway_end_to_end(zenoh_pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    """The entry point as deployed: ``python -m gateway`` in its own process between the soft
    PLC and Zenoh; the HMI's commands (ack, AUTO) and the targets go over Zenoh only."""
    import json
    import subprocess
    import sys

    from gateway.config import ZenohSettings
    from testkit.ports import free_port

    helped = subprocess.run(
        [sys.executable, "-m", "gateway", "--help"], capture_output=True, text=True
    )
    assert helped.returncode == 0 and "--modbus" in helped.stdout
    zport = free_port()
    unit = unique_unit("proc")
    with SoftPlcProcess(clock_offset_us=OFFSET_US, clock_drift_ppm=DRIFT_PPM) as plc:
        gw = subprocess.Popen(
            [sys.executable, "-m", "gateway", "--unit", unit, "--modbus", f"127.0.0.1:{plc.port}",
             "--zenoh-listen", f"tcp/127.0.0.1:{zport}"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        try:
            conf = ZenohSettings("peer", [], [f"tcp/127.0.0.1:{zport}"]).to_zenoh()
            with zenoh.open(conf) as s:
                status: list[m.StatusMessage] = []
                sub = s.declare_subscriber(
                    m.key_status(unit),
                    lambda x: status.append(m.decode(m.StatusMessage, x.payload.to_bytes())),
                )
                fates = FateLog(s, unit)

                def wait(cond, timeout_s: float, what: str) -> None:  # type: ignore[no-untyped-def]
                    deadline = time.monotonic() + timeout_s
                    while not cond():
                        assert time.monotonic() < deadline, f"timed out: {what}; last {status[-1:]}"
                        time.sleep(0.01)

                def ask(name: str, payload: dict | None = None) -> dict:
                    body = json.dumps(payload).encode() if payload is not None else None
                    return [
                        json.loads(r.ok.payload.to_bytes())
                        for r in s.get(m.key_cmd(unit, name), payload=body, timeout=5)
                    ][0]

                wait(
                    lambda: (
                        bool(status) and status[-1].clock is not None and status[-1].clock.valid
                    ),
                    30,
                    "clock",
                )
                assert ask("ack_fault")["ok"]
                assert ask("mode", {"mode": "auto"})["mode"] == 1
                pub = s.declare_publisher(m.key_targets(unit))
                now = time.monotonic_ns()
                for i in range(5):
                    pub.put(
                        m.encode(
                            target(unit, 900 + i, now + 10 * S + i * 30_000_000, seq=i, lane=i)
                        )
                    )
                wait(lambda: len(fates.ids_with(m.Fate.ACCEPTED)) == 5, 10, "accepted")
                wait(lambda: status[-1].pending_count[2:] == [5], 5, "PLC list holds them")
                assert status[-1].gateway_counters["fate_accepted"] == 5
                pub.undeclare()
                sub.undeclare()
                fates.close()
        finally:
            gw.terminate()
            gw.wait(timeout=10)


@pytest.mark.process
def test_slow_link_to_the_soft_plc_never_fires_on_a_bad_clock(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    """The real PLC behind a link that answers in 8-24 ms: every request still works, but the
    clock cannot be bracketed well enough, so ClockSyncValid stays 0, the PLC refuses AUTO, and
    the targets are dropped and reported (expired) - none reaches a list."""
    from testkit.links import DelayProxy

    a, b = zenoh_pair
    pmap = softplc_map()

    async def body(plc: SoftPlcProcess) -> None:
        proxy = DelayProxy(plc.port, delay_s=0.004, jitter_s=0.008)
        pport = await proxy.start()
        unit = unique_unit("slow")
        fates = FateLog(b, unit)
        cfg = make_config(unit, pport)
        cfg = dataclasses.replace(cfg, modbus=dataclasses.replace(cfg.modbus, timeout_s=1.0))
        gw_task = None
        from gateway.core import Gateway

        gw = Gateway(cfg, a, pmap=pmap)
        gw_task = asyncio.create_task(gw.run())
        try:
            await until(lambda: gw.ready.is_set(), 10, "link up")
            await until(lambda: gw.clock.exchanges >= 15, 20, "exchanges through the slow link")
            est = gw.clock_estimate()
            assert not est.valid and "uncertainty" in est.reason, est
            reply = await gw.command("mode", b'{"mode": "auto"}')
            assert reply["mode"] != 1  # the PLC refuses AUTO without a valid clock
            pub = b.declare_publisher(m.key_targets(unit))
            now = time.monotonic_ns()
            for i in range(3):
                pub.put(m.encode(target(unit, 400 + i, now + 300_000_000, seq=i)))
            await until(lambda: len(fates.ids_with(m.Fate.EXPIRED)) == 3, 10, "expired, reported")
            st = await gw.read_status()
            assert st["pending_count"] == [0, 0, 0] and not st["flags"]["clock_sync_valid"]
            pub.undeclare()
        finally:
            gw.stop()
            with contextlib.suppress(asyncio.CancelledError):
                await gw_task
            fates.close()
            await proxy.stop()

    with SoftPlcProcess(clock_offset_us=OFFSET_US, clock_drift_ppm=DRIFT_PPM) as plc:
        asyncio.run(body(plc))
