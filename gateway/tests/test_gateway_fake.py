"""Gateway behaviour against the fake PLC (testkit.fake_plc.FakePlc), where faults come on cue:
lost answers, slow answers, restarts, dropped connections, bad and reordered messages."""

from __future__ import annotations

import asyncio
import json
import logging
import time

import pytest
import zenoh

from gateway import messages as m
from gateway.tests.conftest import FateLog, make_config, running_gateway, target, unique_unit, until
from testkit.fake_plc import FakePlc
from testkit.links import DelayProxy

S = 1_000_000_000


def run(coro: object) -> None:
    asyncio.run(coro)  # type: ignore[arg-type]


def assert_no_double(plc: FakePlc) -> None:
    doubles = {tid: n for tid, n in plc.stats.accepted.items() if n > 1}
    assert not doubles, f"ids accepted twice by the PLC: {doubles}"
    fired_twice = {tid: n for tid, n in plc.stats.fired.items() if n > 1}
    assert not fired_twice, f"ids fired twice: {fired_twice}"


def test_zenoh_to_plc_list_with_converted_time(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    a, b = zenoh_pair

    async def body() -> None:
        plc = FakePlc(clock_offset_us=7_000_000_000, clock_drift_ppm=50)
        port = await plc.start()
        unit = unique_unit()
        fates = FateLog(b, unit)
        async with running_gateway(make_config(unit, port), a, b, plc.map) as gw:
            pub = b.declare_publisher(m.key_targets(unit))
            t0 = time.monotonic_ns() + 3 * S
            sent = {}
            for i in range(40):
                msg = target(
                    unit, 1000 + i, t0 + i * 1_000_000, seq=i, lst=list(m.TargetList)[i % 3]
                )
                sent[msg.id] = msg
                pub.put(m.encode(msg))
            await until(lambda: len(fates.ids_with(m.Fate.ACCEPTED)) == 40, 10, "40 accepted")
            for tid, msg in sent.items():
                li = m.LIST_INDEX[msg.list]
                entry = plc.lists[li][tid]
                # the fire time in the PLC's list is the PC time converted to the PLC clock,
                # within the uncertainty the gateway claims for it
                unc = gw.clock_estimate().uncertainty_at(msg.t_fire_ns)
                assert abs(entry.fire_us - plc.plc_clock_us(msg.t_fire_ns)) <= max(unc, 100)
                assert entry.lane == msg.lane and entry.duration_ms == (
                    msg.duration_ms if msg.list == m.TargetList.SPRAY else 0
                )
            assert gw.counters.batches < 40  # targets were batched
            assert gw.counters.rejected == 0
            pub.undeclare()
        fates.close()
        assert_no_double(plc)
        await plc.stop()

    run(body())


def test_lost_answers_are_retried_without_double_entries(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    a, b = zenoh_pair

    async def body() -> None:
        plc = FakePlc()
        port = await plc.start()
        unit = unique_unit()
        fates = FateLog(b, unit)
        async with running_gateway(make_config(unit, port), a, b, plc.map) as gw:
            pub = b.declare_publisher(m.key_targets(unit))
            plc.lose_answers = 3  # the next 3 writes are applied, their answers lost
            t0 = time.monotonic_ns() + 3 * S
            for i in range(30):
                pub.put(m.encode(target(unit, 2000 + i, t0 + i * 1_000_000, seq=i)))
            await until(lambda: len(fates.ids_with(m.Fate.ACCEPTED)) == 30, 15, "30 accepted")
            assert gw.counters.link_errors >= 1
            assert set(plc.lists[2]) == {2000 + i for i in range(30)}
            for i in range(30):
                assert plc.stats.accepted[2000 + i] == 1
            pub.undeclare()
        fates.close()
        assert_no_double(plc)
        await plc.stop()

    run(body())


def test_malformed_duplicate_out_of_order(zenoh_pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = zenoh_pair

    async def body() -> None:
        plc = FakePlc()
        port = await plc.start()
        unit = unique_unit()
        fates = FateLog(b, unit)
        async with running_gateway(make_config(unit, port), a, b, plc.map) as gw:
            pub = b.declare_publisher(m.key_targets(unit))
            t0 = time.monotonic_ns() + 3 * S
            good = target(unit, 3001, t0, seq=10)
            bad = [
                b"not json",
                b"{}",
                json.dumps({**json.loads(m.encode(good)), "v": 2}).encode(),
                json.dumps({**json.loads(m.encode(good)), "lane": -1}).encode(),
                json.dumps({**json.loads(m.encode(good)), "extra": 1}).encode(),
                json.dumps({**json.loads(m.encode(good)), "action": "explode"}).encode(),
                json.dumps({**json.loads(m.encode(good)), "unit": "other"}).encode(),
            ]
            for payload in bad:
                pub.put(payload)
            pub.put(m.encode(good))
            await until(lambda: m.Fate.ACCEPTED in fates.of(3001), 5, "accepted")
            pub.put(m.encode(good))  # duplicate
            await until(lambda: m.Fate.DUPLICATE in fates.of(3001), 5, "duplicate")
            # out of order: the update (seq 12) overtakes the add (seq 11) of target 3002
            upd = target(unit, 3002, t0 + 50_000_000, seq=12, action=m.Action.UPDATE)
            add = target(unit, 3002, t0 + 10_000_000, seq=11)
            pub.put(m.encode(upd))
            await until(lambda: m.Fate.ACCEPTED in fates.of(3002), 5, "3002 accepted")
            pub.put(m.encode(add))
            await until(lambda: m.Fate.STALE in fates.of(3002), 5, "3002 stale")
            assert abs(plc.lists[2][3002].fire_us - plc.plc_clock_us(upd.t_fire_ns)) < 500
            # update then cancel of 3001
            pub.put(m.encode(target(unit, 3001, t0 + 20_000_000, seq=13, action=m.Action.UPDATE)))
            await until(lambda: m.Fate.UPDATED in fates.of(3001), 5, "updated")
            assert abs(plc.lists[2][3001].fire_us - plc.plc_clock_us(t0 + 20_000_000)) < 500
            pub.put(m.encode(target(unit, 3001, t0, seq=14, action=m.Action.CANCEL)))
            await until(lambda: m.Fate.CANCELLED in fates.of(3001), 5, "cancelled")
            assert 3001 not in plc.lists[2]
            # a target whose time has passed is dropped and reported, never sent
            pub.put(m.encode(target(unit, 3003, time.monotonic_ns() - S, seq=15)))
            await until(lambda: m.Fate.EXPIRED in fates.of(3003), 5, "expired")
            assert 3003 not in plc.stats.accepted
            assert gw.counters.rejected == len(bad)
            assert gw.counters.duplicate_msgs == 1 and gw.counters.stale_msgs == 1
            pub.undeclare()
        fates.close()
        assert_no_double(plc)
        await plc.stop()

    run(body())


def test_plc_restart_resends_future_targets_only(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    a, b = zenoh_pair

    async def body() -> None:
        plc = FakePlc(clock_offset_us=5_000_000)
        port = await plc.start()
        unit = unique_unit()
        fates = FateLog(b, unit)
        async with running_gateway(make_config(unit, port), a, b, plc.map) as gw:
            pub = b.declare_publisher(m.key_targets(unit))
            now = time.monotonic_ns()
            soon = [
                target(unit, 4000 + i, now + 300_000_000 + i * 1_000_000, seq=i) for i in range(5)
            ]
            later = [
                target(unit, 4100 + i, now + 6 * S + i * 1_000_000, seq=10 + i) for i in range(5)
            ]
            for msg in soon + later:
                pub.put(m.encode(msg))
            await until(lambda: len(fates.ids_with(m.Fate.ACCEPTED)) == 10, 5, "10 accepted")
            await until(
                lambda: all(msg.id in plc.stats.fired for msg in soon), 5, "soon ones fired"
            )
            plc.restart()  # memory cleared, clock restarts at its offset, connection dropped
            await until(lambda: gw.counters.plc_restarts == 1, 5, "restart detected")
            await until(lambda: set(plc.lists[2]) == {msg.id for msg in later}, 10, "resent")
            await until(
                lambda: fates.ids_with(m.Fate.RESENT) == {msg.id for msg in later}, 5, "resent"
            )
            for msg in later:  # converted with the new clock estimate
                assert abs(plc.lists[2][msg.id].fire_us - plc.plc_clock_us(msg.t_fire_ns)) < 500
            pub.undeclare()
        fates.close()
        assert_no_double(plc)
        await plc.stop()

    run(body())


def test_connection_dropped_and_slow_plc(zenoh_pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = zenoh_pair

    async def body() -> None:
        plc = FakePlc()
        plc_port = await plc.start()
        proxy = DelayProxy(plc_port)
        port = await proxy.start()
        unit = unique_unit()
        fates = FateLog(b, unit)
        async with running_gateway(make_config(unit, port), a, b, plc.map) as gw:
            pub = b.declare_publisher(m.key_targets(unit))
            t0 = time.monotonic_ns() + 5 * S
            # the PLC goes away: targets published meanwhile are delivered after the reconnect
            proxy.refuse = True
            proxy.drop_all()
            for i in range(10):
                pub.put(m.encode(target(unit, 5000 + i, t0 + i * 1_000_000, seq=i)))
            await until(lambda: not gw.ready.is_set(), 5, "link down noticed")
            proxy.refuse = False
            await until(
                lambda: len(fates.ids_with(m.Fate.ACCEPTED)) == 10, 10, "accepted after reconnect"
            )
            assert gw.counters.reconnects >= 1
            # a PLC that answers slowly (30 ms, below the 200 ms timeout): still all accepted
            plc.answer_delay_s = 0.03
            for i in range(10, 20):
                pub.put(m.encode(target(unit, 5000 + i, t0 + i * 1_000_000, seq=i)))
            await until(lambda: len(fates.ids_with(m.Fate.ACCEPTED)) == 20, 15, "accepted slowly")
            # slower than the timeout for a while: retries and reconnects, still exactly once
            plc.answer_delay_s = 0.25
            for i in range(20, 30):
                pub.put(m.encode(target(unit, 5000 + i, t0 + i * 1_000_000, seq=i)))
            await until(lambda: gw.counters.link_errors >= 2, 10, "timeouts")
            plc.answer_delay_s = 0.0
            await until(
                lambda: len(fates.ids_with(m.Fate.ACCEPTED)) == 30, 15, "accepted after timeouts"
            )
            assert set(plc.lists[2]) == {5000 + i for i in range(30)}
            pub.undeclare()
        fates.close()
        assert_no_double(plc)
        await proxy.stop()
        await plc.stop()

    run(body())


def test_commands_and_status(zenoh_pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = zenoh_pair

    async def body() -> None:
        plc = FakePlc()
        port = await plc.start()
        unit = unique_unit()
        status: list[m.StatusMessage] = []
        sub = b.declare_subscriber(
            m.key_status(unit),
            lambda s: status.append(m.decode(m.StatusMessage, s.payload.to_bytes())),
        )
        async with running_gateway(
            make_config(unit, port, lead_time_us=[1000, 2000, 3000]), a, b, plc.map
        ):

            def query(name: str, payload: dict | None = None) -> dict:
                body = json.dumps(payload).encode() if payload is not None else None
                replies = list(b.get(m.key_cmd(unit, name), payload=body, timeout=5.0))
                assert len(replies) == 1, [
                    r.ok.payload.to_bytes() if r.ok else r.err.payload.to_bytes() for r in replies
                ]
                return json.loads(replies[0].ok.payload.to_bytes())

            loop = asyncio.get_running_loop()
            r = await loop.run_in_executor(
                None, query, "manual", {"kind": "pulse_nozzle", "index": 4, "pulse_ms": 30}
            )
            assert r["ok"] and r["result"] == 1
            assert [plc.get("ManualRequest", i) for i in range(1, 4)] == [2, 4, 30]
            assert [plc.get("LeadTimeUs", i) for i in range(3)] == [1000, 2000, 3000]
            r = await loop.run_in_executor(None, query, "lead_times", {"lead_time_us": [5, 6, 7]})
            assert r["ok"] and [plc.get("LeadTimeUs", i) for i in range(3)] == [5, 6, 7]
            r = await loop.run_in_executor(
                None, query, "manual", {"kind": "pulse_nozzle", "index": 4}
            )
            assert not r["ok"] and "pulse_ms" in r["error"]
            r = await loop.run_in_executor(None, query, "nonsense", {})
            assert not r["ok"] and "unknown command" in r["error"]
            r = await loop.run_in_executor(None, query, "ack_fault")
            assert r["ok"] and plc.get("CommandWord") == 0
            r = await loop.run_in_executor(None, query, "status")
            assert r["ok"] and r["status"]["unit"] == unit
            await until(
                lambda: any(
                    st.connected
                    and st.clock is not None
                    and st.clock.valid
                    and st.flags.get("clock_sync_valid")
                    and st.flags.get("heartbeat_ok")
                    and st.gateway_counters.get("received") is not None
                    for st in list(status)
                ),
                5,
                "a status message with the PLC's flags and a valid clock",
            )
        sub.undeclare()
        await plc.stop()

    run(body())


def test_two_units_on_one_zenoh_network(zenoh_pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = zenoh_pair

    async def body() -> None:
        plc1, plc2 = FakePlc(), FakePlc(clock_offset_us=10**9)
        p1, p2 = await plc1.start(), await plc2.start()
        u1, u2 = unique_unit("left"), unique_unit("right")
        f1, f2 = FateLog(b, u1), FateLog(b, u2)
        async with (
            running_gateway(make_config(u1, p1), a, b, plc1.map),
            running_gateway(make_config(u2, p2), a, b, plc2.map),
        ):
            t0 = time.monotonic_ns() + 3 * S
            pub1 = b.declare_publisher(m.key_targets(u1))
            pub2 = b.declare_publisher(m.key_targets(u2))
            for i in range(5):
                pub1.put(m.encode(target(u1, 100 + i, t0, seq=i)))
                pub2.put(m.encode(target(u2, 200 + i, t0, seq=i)))
            await until(lambda: len(f1.ids_with(m.Fate.ACCEPTED)) == 5, 5, "unit 1")
            await until(lambda: len(f2.ids_with(m.Fate.ACCEPTED)) == 5, 5, "unit 2")
            assert set(plc1.lists[2]) == {100 + i for i in range(5)}
            assert set(plc2.lists[2]) == {200 + i for i in range(5)}
            assert f1.ids_with(m.Fate.ACCEPTED) == {100 + i for i in range(5)}
            pub1.undeclare()
            pub2.undeclare()
        f1.close()
        f2.close()
        await plc1.stop()
        await plc2.stop()

    run(body())


def test_safe_clears_and_targets_wait_for_auto(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    a, b = zenoh_pair

    async def body() -> None:
        plc = FakePlc()
        port = await plc.start()
        unit = unique_unit()
        fates = FateLog(b, unit)
        async with running_gateway(make_config(unit, port), a, b, plc.map) as gw:
            pub = b.declare_publisher(m.key_targets(unit))
            now = time.monotonic_ns()
            pub.put(m.encode(target(unit, 6001, now + 5 * S, seq=1)))
            pub.put(m.encode(target(unit, 6000, now + 5 * S, seq=0, lane=1)))
            await until(lambda: m.Fate.ACCEPTED in fates.of(6001), 5, "accepted")
            await until(lambda: m.Fate.ACCEPTED in fates.of(6000), 5, "accepted")
            plc.mode = 2  # MANUAL: lists kept, ADDs wait, but a CANCEL goes out at once
            await until(lambda: gw.plc_mode == 2, 5, "gateway sees MANUAL")
            pub.put(m.encode(target(unit, 6000, now, seq=5, action=m.Action.CANCEL)))
            await until(lambda: m.Fate.CANCELLED in fates.of(6000), 5, "cancelled in MANUAL")
            assert 6000 not in plc.lists[2] and 6001 in plc.lists[2]
            plc.mode = 0  # the PLC trips to SAFE (e.g. E-stop): lists cleared
            await until(lambda: m.Fate.CLEARED in fates.of(6001), 5, "cleared reported")
            # while not in AUTO, targets wait; one whose time passes meanwhile expires
            pub.put(m.encode(target(unit, 6002, now + 5 * S, seq=2)))
            pub.put(m.encode(target(unit, 6003, time.monotonic_ns() + 100_000_000, seq=3)))
            await until(lambda: m.Fate.EXPIRED in fates.of(6003), 5, "6003 expired")
            assert fates.of(6002) == [] and 6002 not in plc.stats.accepted
            plc.mode = 1  # AUTO again (the technician acknowledged and asked for AUTO)
            await until(lambda: m.Fate.ACCEPTED in fates.of(6002), 5, "6002 accepted in AUTO")
            assert 6003 not in plc.stats.accepted
            pub.undeclare()
        fates.close()
        assert_no_double(plc)
        await plc.stop()

    run(body())


def test_clock_jump_without_restart_moves_pending_targets(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    """The PLC's clock jumps 50 ms (no restart: its session and lists are kept): clocksync sees a
    step, the gateway checks the session and sends the pending targets again as UPDATEs converted
    with the new clock, so they still fire at their PC time."""
    a, b = zenoh_pair

    async def body() -> None:
        plc = FakePlc(clock_offset_us=1_000_000)
        port = await plc.start()
        unit = unique_unit()
        fates = FateLog(b, unit)
        async with running_gateway(make_config(unit, port), a, b, plc.map) as gw:
            pub = b.declare_publisher(m.key_targets(unit))
            t_fire = time.monotonic_ns() + 6 * S
            pub.put(m.encode(target(unit, 8001, t_fire, seq=1)))
            await until(lambda: m.Fate.ACCEPTED in fates.of(8001), 5, "accepted")
            plc.clock_offset_us += 50_000  # the PLC clock jumps forward by 50 ms
            await until(lambda: gw.counters.clock_steps == 1, 10, "step seen")
            await until(lambda: m.Fate.UPDATED in fates.of(8001), 10, "re-sent as UPDATE")
            assert gw.counters.plc_restarts == 0
            assert abs(plc.lists[2][8001].fire_us - plc.plc_clock_us(t_fire)) < 1000
            assert plc.stats.accepted[8001] == 1
            pub.undeclare()
        fates.close()
        assert_no_double(plc)
        await plc.stop()

    run(body())


def test_versions_arriving_while_a_batch_is_in_flight(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    """A slow PLC keeps a batch in flight while newer versions of its targets arrive: each fate
    names the version it answers; an UPDATE queued behind an accepted ADD goes out as UPDATE; a
    CANCEL queued behind a refused ADD is reported at once (nothing to cancel)."""
    a, b = zenoh_pair

    async def body() -> None:
        plc = FakePlc(list_size=1)  # one slot: the second ADD is refused FULL
        port = await plc.start()
        unit = unique_unit()
        fates = FateLog(b, unit)
        async with running_gateway(make_config(unit, port), a, b, plc.map) as gw:
            pub = b.declare_publisher(m.key_targets(unit))
            t0 = time.monotonic_ns() + 5 * S
            plc.answer_delay_s = 0.05
            # a first batch keeps the link busy while 9001 and 9002 queue for the next one
            pub.put(m.encode(target(unit, 9000, t0, seq=0, lst=m.TargetList.FRONT_STAMP)))
            await until(lambda: 9000 in gw.targets and gw.targets[9000].inflight, 5, "first batch")
            pub.put(m.encode(target(unit, 9001, t0, seq=1)))
            pub.put(m.encode(target(unit, 9002, t0 + 100_000_000, seq=2)))
            await until(
                lambda: all(i in gw.targets and gw.targets[i].inflight for i in (9001, 9002)),
                5,
                "9001 and 9002 in flight together",
            )
            pub.put(m.encode(target(unit, 9001, t0 + 10_000_000, seq=3, action=m.Action.UPDATE)))
            pub.put(m.encode(target(unit, 9002, t0, seq=4, action=m.Action.CANCEL)))
            await until(lambda: m.Fate.UPDATED in fates.of(9001), 10, "9001 updated")
            await until(lambda: m.Fate.CANCELLED in fates.of(9002), 10, "9002 cancel reported")
            by_seq = {(f.id, f.seq): f.fate for f in list(fates.fates)}
            assert by_seq[(9001, 1)] == m.Fate.ACCEPTED and by_seq[(9001, 3)] == m.Fate.UPDATED
            assert by_seq[(9002, 2)] == m.Fate.FULL and by_seq[(9002, 4)] == m.Fate.CANCELLED
            assert abs(plc.lists[2][9001].fire_us - plc.plc_clock_us(t0 + 10_000_000)) < 1000
            assert 9002 not in plc.stats.accepted
            pub.undeclare()
        fates.close()
        plc.answer_delay_s = 0.0
        await plc.stop()

    run(body())


def test_batches_are_paced_to_the_scan_and_nothing_is_lost(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    """Targets arriving ten times faster than the PLC scans: the gateway batches them and writes
    a batch over one the PLC has not applied only when a scan period has passed since that one's
    write was answered (so only a late scan can cost a batch); every target is answered once."""
    a, b = zenoh_pair
    cycle_s = 0.02

    async def body() -> None:
        plc = FakePlc(cycle_s=cycle_s)
        port = await plc.start()
        unit = unique_unit()
        fates = FateLog(b, unit)
        ids = list(range(20_000, 20_060))
        cfg = make_config(unit, port, scan_period_ms=cycle_s * 1000)
        async with running_gateway(cfg, a, b, plc.map) as gw:
            assert gw.scan_period_s == cycle_s
            pub = b.declare_publisher(m.key_targets(unit))
            t0 = time.monotonic_ns() + 5 * S
            for k, tid in enumerate(ids):  # one every 2 ms, on 9 lanes of the three lists
                msg = target(unit, tid, t0 + k * 40_000_000, seq=k, lane=k % 9)
                pub.put(m.encode(msg.model_copy(update={"list": list(m.TargetList)[k % 3]})))
                await asyncio.sleep(0.002)
            await until(lambda: all(fates.of(i) for i in ids), 20, "every target answered")
            pub.undeclare()
        fates.close()
        await plc.stop()
        for tid in ids:
            assert len(fates.of(tid)) == 1, (tid, fates.of(tid))
            assert plc.stats.accepted.get(tid, 0) <= 1
        writes = plc.stats.mailbox_writes
        batches = {seq for _, _, seq, _ in writes}
        assert len(batches) < len(ids) / 3  # batched, about one batch per scan
        for (_, answered, _, _), (received, _, _, overwrote) in zip(
            writes, writes[1:], strict=False
        ):
            if overwrote:  # only after a scan period: the scan was late, the gateway was not
                assert received - answered >= cycle_s * 1.05, (received - answered, writes)

    run(body())


def test_stop_ends_run_even_before_it_started(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    a, _ = zenoh_pair

    async def body() -> None:
        plc = FakePlc()
        port = await plc.start()
        from gateway.core import Gateway

        gw = Gateway(make_config(unique_unit(), port), a, pmap=plc.map)
        gw.stop()  # before run(): run returns at once, and cleans up
        await asyncio.wait_for(gw.run(), 10)
        gw2 = Gateway(make_config(unique_unit(), port), a, pmap=plc.map)
        task = asyncio.create_task(gw2.run())
        await until(lambda: gw2.ready.is_set(), 5, "running")
        for _ in range(20):  # stop while requests are in flight, from the loop's own thread
            await asyncio.sleep(0.003)
        gw2.stop()
        await asyncio.wait_for(task, 10)  # returns normally, no second cancel needed
        assert not gw2.link.connected
        await plc.stop()

    run(body())


def test_overwritten_batches_are_sent_again_once(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    """Pipelined FC23 writes: a batch written again before a scan applied the previous one
    overwrites it; the gateway sees the skipped sequence number and sends those records again.
    Nothing is lost, nothing enters a list twice."""
    a, b = zenoh_pair

    async def body() -> None:
        plc = FakePlc()
        port = await plc.start()
        unit = unique_unit()
        fates = FateLog(b, unit)
        async with running_gateway(make_config(unit, port), a, b, plc.map) as gw:
            assert gw._pipeline
            pub = b.declare_publisher(m.key_targets(unit))
            await until(lambda: gw.clock_estimate().valid, 10, "clock valid")
            plc.mailbox_paused = True  # the scans stop applying MbxRequest
            t0 = time.monotonic_ns() + 3 * S
            for burst in range(3):
                for i in range(8):
                    k = burst * 8 + i
                    pub.put(m.encode(target(unit, 9100 + k, t0 + k * 1_000_000, seq=k)))
                await until(lambda n=burst: gw.counters.batches > n, 5, f"batch {burst} written")
            await until(lambda: gw.counters.batches_overwritten >= 2, 5, "batches overwritten")
            assert not fates.ids_with(m.Fate.ACCEPTED)  # nothing was applied while paused
            plc.mailbox_paused = False
            ids = {9100 + k for k in range(24)}
            await until(lambda: fates.ids_with(m.Fate.ACCEPTED) == ids, 10, "24 accepted")
            assert set(plc.lists[2]) == ids
            assert all(plc.stats.accepted[tid] == 1 for tid in ids)
            for tid in ids:
                assert fates.of(tid).count(m.Fate.ACCEPTED) == 1
            pub.undeclare()
        fates.close()
        assert_no_double(plc)
        await plc.stop()

    run(body())


def test_fc16_mode_same_guarantees(zenoh_pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    """``pipeline = false``: FC16 writes and FC3 polls, lost answers retried, no double entries."""
    a, b = zenoh_pair

    async def body() -> None:
        plc = FakePlc()
        port = await plc.start()
        unit = unique_unit()
        fates = FateLog(b, unit)
        async with running_gateway(make_config(unit, port, pipeline=False), a, b, plc.map) as gw:
            assert not gw._pipeline
            pub = b.declare_publisher(m.key_targets(unit))
            plc.lose_answers = 3
            t0 = time.monotonic_ns() + 3 * S
            for i in range(30):
                pub.put(m.encode(target(unit, 9300 + i, t0 + i * 1_000_000, seq=i)))
            await until(lambda: len(fates.ids_with(m.Fate.ACCEPTED)) == 30, 15, "30 accepted")
            assert gw.counters.link_errors >= 1 and gw.counters.batches_overwritten == 0
            assert all(plc.stats.accepted[9300 + i] == 1 for i in range(30))
            pub.undeclare()
        fates.close()
        assert_no_double(plc)
        await plc.stop()

    run(body())


def test_records_sent_again_are_answered_outside_auto(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    """Records of an overwritten batch still go out when the PLC left AUTO meanwhile: the PLC
    answers them (NOT_AUTO), so every target gets its fate and none is left waiting."""
    a, b = zenoh_pair

    async def body() -> None:
        plc = FakePlc()
        port = await plc.start()
        unit = unique_unit()
        fates = FateLog(b, unit)
        async with running_gateway(make_config(unit, port), a, b, plc.map) as gw:
            pub = b.declare_publisher(m.key_targets(unit))
            await until(lambda: gw.clock_estimate().valid, 10, "clock valid")
            plc.mailbox_paused = True
            t0 = time.monotonic_ns() + 3 * S
            for burst in range(2):
                for i in range(6):
                    k = burst * 6 + i
                    pub.put(m.encode(target(unit, 9500 + k, t0 + k * 1_000_000, seq=k)))
                await until(lambda n=burst: gw.counters.batches > n, 5, f"batch {burst} written")
            await until(lambda: gw.counters.batches_overwritten >= 1, 5, "a batch overwritten")
            plc.mode = 2  # MANUAL: ADDs are refused from now on
            await until(lambda: gw.plc_mode == 2, 5, "gateway saw MANUAL")
            plc.mailbox_paused = False
            ids = {9500 + k for k in range(12)}

            def finals() -> dict[int, list[m.Fate]]:
                with fates._lock:
                    out: dict[int, list[m.Fate]] = {}
                    for f in fates.fates:
                        if f.final:
                            out.setdefault(f.id, []).append(f.fate)
                    return out

            await until(lambda: set(finals()) == ids, 10, "a final fate for every target")
            assert all(m.Fate.NOT_AUTO in v for v in finals().values())
            assert not plc.stats.accepted
            pub.undeclare()
        fates.close()
        await plc.stop()

    run(body())


def test_plc_outcomes_are_final_fates(zenoh_pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    """Each target the PLC held gets the PLC's outcome from its outcome ring: fired (timed when
    it fired, the PLC's time converted to the PC clock), missed (the actuators never ready) or
    cleared (SAFE; named by the PLC, so the gateway's own SAFE sweep adds nothing); never two."""
    a, b = zenoh_pair

    async def body() -> None:
        plc = FakePlc(clock_offset_us=7_000_000_000, clock_drift_ppm=30)
        port = await plc.start()
        unit = unique_unit()
        fates = FateLog(b, unit)
        async with running_gateway(make_config(unit, port), a, b, plc.map) as gw:
            pub = b.declare_publisher(m.key_targets(unit))
            now = time.monotonic_ns()
            fire = [target(unit, 7000 + i, now + S // 2 + i * 5_000_000, seq=i) for i in range(5)]
            lists = list(m.TargetList)
            far = [
                target(unit, 7100 + i, now + 20 * S, seq=10 + i, lst=lists[i % 3], lane=i)
                for i in range(4)
            ]
            for msg in fire + far:
                pub.put(m.encode(msg))
            await until(lambda: len(fates.ids_with(m.Fate.ACCEPTED)) == 9, 10, "9 accepted")
            await until(
                lambda: fates.ids_with(m.Fate.FIRED) == {x.id for x in fire}, 10, "fired fates"
            )
            fired_at = {tid: t for code, _, tid, t in plc.stats.outcomes if code == 1}
            for msg in fire:
                (fm,) = [f for f in fates.of_id(msg.id) if f.fate == m.Fate.FIRED]
                assert fm.final and fm.plc_code == 1 and fm.seq == msg.seq
                # t_ns is the PLC's time of the shot on the PC clock: mapped back exactly (the
                # fake's clock is known), within the uncertainty the gateway claims
                unc = gw.clock_estimate().uncertainty_at(fm.t_ns)
                assert abs(plc.plc_clock_us(fm.t_ns) - fired_at[msg.id]) <= max(unc, 200)
                assert fates.of(msg.id) == [m.Fate.ACCEPTED, m.Fate.FIRED]
            # the actuators never get ready: due targets are MISSED, never fired
            plc.hold_fire = True
            now = time.monotonic_ns()
            miss = [target(unit, 7200 + i, now + S // 2, seq=20 + i, lane=i) for i in range(3)]
            for msg in miss:
                pub.put(m.encode(msg))
            await until(
                lambda: fates.ids_with(m.Fate.MISSED) == {x.id for x in miss}, 10, "missed fates"
            )
            assert not any(x.id in plc.stats.fired for x in miss)
            for msg in miss:
                assert fates.of(msg.id) == [m.Fate.ACCEPTED, m.Fate.MISSED]
            plc.hold_fire = False
            # SAFE: the lists are cleared; every cleared id named by the PLC
            plc.mode = 0
            await until(
                lambda: fates.ids_with(m.Fate.CLEARED) == {x.id for x in far}, 10, "cleared fates"
            )
            await until(lambda: gw.plc_mode == 0, 5, "gateway saw SAFE")
            for msg in far:
                (fm,) = [f for f in fates.of_id(msg.id) if f.fate == m.Fate.CLEARED]
                assert fm.plc_code == 3 and "PLC" in fm.detail
            st = gw.status_message().gateway_counters
            assert st["outcomes"] == 5 + 3 + 4 and st["outcomes_lost"] == 0
            assert st["fate_fired"] == 5 and st["fate_missed"] == 3 and st["fate_cleared"] == 4
            assert not gw.targets  # nothing left waiting for an outcome
            pub.undeclare()
        fates.assert_one_outcome()
        fates.close()
        assert_no_double(plc)
        await plc.stop()

    run(body())


def test_outcomes_lost_when_more_than_the_ring_arrive_between_reads(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session], caplog: pytest.LogCaptureFixture
) -> None:
    """40 targets fire in one scan, the gateway reads the ring once a second: it reports the 15
    the ring still holds and counts (and logs) the 25 it lost; those keep their last fate."""
    a, b = zenoh_pair

    async def body() -> None:
        plc = FakePlc()
        port = await plc.start()
        unit = unique_unit()
        fates = FateLog(b, unit)
        cfg = make_config(unit, port, status_period_ms=1000.0)
        async with running_gateway(cfg, a, b, plc.map) as gw:
            await until(lambda: gw.plc_mode == 1, 5, "gateway sees AUTO")
            pub = b.declare_publisher(m.key_targets(unit))
            t0 = time.monotonic_ns() + S
            msgs = [target(unit, 7500 + i, t0, seq=i, lane=i % 9) for i in range(40)]
            for msg in msgs:
                pub.put(m.encode(msg))
            await until(lambda: len(fates.ids_with(m.Fate.ACCEPTED)) == 40, 10, "40 accepted")
            await until(lambda: len(plc.stats.fired) == 40, 5, "40 fired in one scan")
            assert len({t for code, _, _, t in plc.stats.outcomes}) == 1
            await until(lambda: gw.counters.outcomes_lost == 25, 5, "lost outcomes counted")
            # the ring holds the 15 written last (the fake fires in the order it accepted them)
            last = {tid for _, _, tid, _ in plc.stats.outcomes[25:]}
            await until(lambda: fates.ids_with(m.Fate.FIRED) == last, 5, "fates of the last 15")
            assert gw.counters.outcomes == 15
            assert gw.status_message().gateway_counters["outcomes_lost"] == 25
            pub.undeclare()
        fates.assert_one_outcome()
        fates.close()
        await plc.stop()

    with caplog.at_level(logging.WARNING, logger="gateway.outcomes"):
        run(body())
    assert "25 outcomes overwritten" in caplog.text


def test_plc_restart_resets_the_outcome_reader(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session], caplog: pytest.LogCaptureFixture
) -> None:
    """After a PLC restart its count starts from 0: the reader starts there too (at the restart
    the gateway detects, not by noticing the count went back), so the new life's first outcomes
    are reported even when they outnumber the old life's."""
    a, b = zenoh_pair

    async def body() -> None:
        plc = FakePlc()
        port = await plc.start()
        unit = unique_unit()
        fates = FateLog(b, unit)
        async with running_gateway(make_config(unit, port), a, b, plc.map) as gw:
            pub = b.declare_publisher(m.key_targets(unit))
            now = time.monotonic_ns()
            old = [target(unit, 7600 + i, now + S // 2, seq=i, lane=i) for i in range(3)]
            for msg in old:
                pub.put(m.encode(msg))
            await until(lambda: fates.ids_with(m.Fate.FIRED) == {x.id for x in old}, 10, "old")
            assert gw.outcomes is not None and gw.outcomes.reader.last == 3
            plc.restart()
            await until(lambda: gw.counters.plc_restarts == 1, 5, "restart detected")
            await until(lambda: gw.ready.is_set() and gw.plc_mode == 1, 10, "AUTO again")
            now = time.monotonic_ns()
            new = [target(unit, 7700 + i, now + S // 2, seq=i, lane=i) for i in range(6)]
            for msg in new:
                pub.put(m.encode(msg))
            await until(lambda: fates.ids_with(m.Fate.FIRED) >= {x.id for x in new}, 10, "new")
            assert gw.counters.outcomes_lost == 0
            pub.undeclare()
        fates.assert_one_outcome()
        fates.close()
        assert_no_double(plc)
        await plc.stop()

    with caplog.at_level(logging.WARNING, logger="gateway.outcomes"):
        run(body())
    assert "went back" not in caplog.text
