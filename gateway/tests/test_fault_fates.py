"""Faults that must not leave a target without a report: a PLC restart noticed only after a
target's fire time, and a gateway killed and restarted with its journal."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

import zenoh

from gateway import messages as m
from gateway.journal import Journal
from gateway.tests.conftest import (
    FateLog,
    fake_plc_rig,
    fates_heard,
    make_config,
    running_gateway,
    target,
    unique_unit,
    until,
)
from testkit.fake_plc import FakePlc

S = 1_000_000_000


def test_a_target_whose_time_passed_before_a_plc_restart_was_noticed_is_reported(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    a, b = zenoh_pair

    async def body() -> None:
        async with fake_plc_rig(a, b) as rig:
            plc, unit, gw, fates, pub = rig.plc, rig.unit, rig.gw, rig.fates, rig.pub
            t_fire = time.monotonic_ns() + S // 2
            pub.put(m.encode(target(unit, 6101, t_fire, seq=1)))
            await until(lambda: m.Fate.ACCEPTED in fates.of(6101), 5, "accepted")
            # the PLC answers too late for the link (the gateway cannot read SessionEcho), and
            # restarts: its lists are lost before the target's fire time
            plc.answer_delay_s = 0.5
            plc.restart()
            await until(lambda: time.monotonic_ns() > t_fire + 10_000_000, 5, "fire time passed")
            plc.answer_delay_s = 0.0
            await until(lambda: gw.counters.plc_restarts == 1, 10, "restart detected")
            await until(lambda: m.Fate.CLEARED in fates.of(6101), 5, "a final fate")
            cleared = [f for f in fates.of_id(6101) if f.fate == m.Fate.CLEARED]
            assert len(cleared) == 1 and cleared[0].final and cleared[0].plc_code == 0
            assert "restart" in cleared[0].detail
            assert 6101 not in plc.stats.fired

    asyncio.run(body())


def test_a_gateway_restarted_with_its_journal_takes_its_targets_back(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session], tmp_path: Path
) -> None:
    a, b = zenoh_pair

    async def body() -> None:
        plc = FakePlc()
        port = await plc.start()
        unit = unique_unit()
        fates = FateLog(b, unit)
        config = make_config(unit, port, journal=str(tmp_path / "gw.journal"))
        pub = b.declare_publisher(m.key_targets(unit))
        t0 = time.monotonic_ns() + 2 * S
        try:
            async with running_gateway(config, a, b, plc.map) as gw:
                pub.put(m.encode(target(unit, 6201, t0, seq=1)))  # into the PLC's list
                pub.put(m.encode(target(unit, 6203, t0, seq=2, lane=5)))
                await until(lambda: m.Fate.ACCEPTED in fates.of(6201), 5, "6201 accepted")
                await until(lambda: m.Fate.ACCEPTED in fates.of(6203), 5, "6203 accepted")
                pub.put(m.encode(target(unit, 6203, t0, seq=3, action=m.Action.CANCEL)))
                await until(lambda: m.Fate.CANCELLED in fates.of(6203), 5, "6203 cancelled")
                plc.mode = 2  # MANUAL: the gateway holds new targets
                await until(lambda: gw.plc_mode == 2, 5, "the gateway sees MANUAL")
                pub.put(m.encode(target(unit, 6202, t0 + 50_000_000, seq=4, lane=1)))
                await until(lambda: 6202 in gw.targets and gw.targets[6202].queued, 5, "6202 held")
            # the gateway is gone; its queued target went with it, but not from its journal
            assert plc.stats.accepted.get(6202) is None
            n_before = {tid: len(fates.of(tid)) for tid in (6201, 6202, 6203)}
            plc.mode = 1
            async with running_gateway(config, a, b, plc.map) as gw2:
                await until(lambda: m.Fate.ACCEPTED in fates.of(6202), 5, "6202 sent by gw2")
                await until(
                    lambda: len(fates.of(6201)) >= n_before[6201] + 2, 5, "6201 resent, answered"
                )
                assert fates.of(6201)[n_before[6201]] == m.Fate.RESENT
                assert fates.of(6201)[n_before[6201] + 1] in (m.Fate.UPDATED, m.Fate.ACCEPTED)
                # the finished id is answered by the new gateway itself, not sent
                pub.put(m.encode(target(unit, 6203, t0, seq=5)))
                await until(lambda: len(fates.of(6203)) > n_before[6203], 5, "6203 answered")
                assert fates.of_id(6203)[-1].detail == "id already used and finished"
                await until(
                    lambda: {6201, 6202} <= set(plc.stats.fired), 5, "both fired at their time"
                )
                await until(lambda: m.Fate.FIRED in fates.of(6202), 5, "6202 reported fired")
                assert gw2.counters.resent == 1
            assert plc.stats.fired.get(6201) == 1 and plc.stats.fired.get(6202) == 1
            assert 6203 not in plc.stats.fired
            assert plc.stats.accepted.get(6201) == 1 and plc.stats.accepted.get(6202) == 1
            fates.assert_one_outcome()
        finally:
            pub.undeclare()
            fates.close()
            await plc.stop()

    asyncio.run(body())


def test_the_journal_skips_a_cut_line_and_keeps_the_latest_message(tmp_path: Path) -> None:
    path = tmp_path / "j"
    j = Journal(path)
    j.open(j.load())
    first = target("u", 7, 5 * S, seq=1)
    j.message(first)
    j.sent(7)
    j.message(target("u", 7, 6 * S, seq=2, action=m.Action.UPDATE))
    j.message(target("u", 8, 5 * S, seq=3))
    j.finished(8, 3)
    j.close()
    with open(path, "ab") as f:
        f.write(b'{"m": {"v": 1, "id": 9')  # a write cut by a kill
    st = Journal(path).load()
    assert st.bad_lines == 1
    assert list(st.live) == [7] and st.live[7][0].seq == 2 and st.live[7][1] is True
    assert st.finished == {8: 3}
    j2 = Journal(path)
    j2.open(st)  # compacted: the same state, the cut line gone
    j2.close()
    st2 = Journal(path).load()
    assert (st2.live, st2.finished, st2.bad_lines) == (st.live, st.finished, 0)


def test_targets_taken_back_after_their_fire_time_get_a_final_fate(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session], tmp_path: Path
) -> None:
    """A journal holding targets whose time passed while no gateway ran: one never sent is
    reported expired at once, one sent whose outcome is in the PLC's ring is reported from it,
    one sent whose outcome the ring no longer holds is reported 'outcome not known'."""
    from gateway.outcomes import OC_FIRED
    from gateway.targets import RESTORED_UNKNOWN

    a, b = zenoh_pair

    async def body() -> None:
        plc = FakePlc()
        port = await plc.start()
        unit = unique_unit()
        fates = FateLog(b, unit)
        path = tmp_path / "gw.journal"
        past = time.monotonic_ns() - S // 2
        j = Journal(path)
        j.open(j.load())
        for tid, sent in ((6301, False), (6302, True), (6303, True)):
            j.message(target(unit, tid, past, seq=tid))
            if sent:
                j.sent(tid)
        j.close()
        plc._outcome(OC_FIRED, 2, 6302, plc.plc_clock_us())  # 6303's outcome is gone
        try:
            await fates_heard(a, unit)  # the restored fates go out as the gateway starts
            async with running_gateway(make_config(unit, port, journal=str(path)), a, b, plc.map):
                await until(lambda: m.Fate.EXPIRED in fates.of(6301), 5, "6301 expired")
                await until(lambda: m.Fate.FIRED in fates.of(6302), 5, "6302 from the ring")
                await until(lambda: m.Fate.CLEARED in fates.of(6303), 5, "6303 not known")
            assert [f.detail for f in fates.of_id(6303)] == [RESTORED_UNKNOWN]
            assert [f.fate for f in fates.of_id(6302)] == [m.Fate.FIRED]
            assert all(f.final for tid in (6301, 6302, 6303) for f in fates.of_id(tid))
            assert plc.stats.results == []  # nothing of them sent to the PLC
        finally:
            fates.close()
            await plc.stop()

    asyncio.run(body())


def test_a_target_whose_outcome_is_never_read_gets_a_final_fate(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    """An outcome lost in the ring's overflow (a link drop, a SAFE clearing more than the ring
    holds) left the target at ``accepted`` and the gateway forgot it without a word."""
    a, b = zenoh_pair

    async def body() -> None:
        async with fake_plc_rig(a, b, forget_after_s=0.3) as rig:
            plc, unit, fates, pub = rig.plc, rig.unit, rig.fates, rig.pub
            plc._outcome = lambda *args: None  # type: ignore[method-assign]  # lost, as in an overflow
            t_fire = time.monotonic_ns() + S // 5
            pub.put(m.encode(target(unit, 6301, t_fire, seq=1)))
            await until(lambda: m.Fate.ACCEPTED in fates.of(6301), 5, "accepted")
            await until(lambda: 6301 in plc.stats.fired, 5, "fired by the PLC")
            await until(lambda: m.Fate.CLEARED in fates.of(6301), 5, "a final fate")
            last = fates.of_id(6301)[-1]
            assert last.fate == m.Fate.CLEARED and last.final and last.plc_code == 0
            assert last.detail.startswith("outcome not known")

    asyncio.run(body())
