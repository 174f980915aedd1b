"""A finished id (cancelled, fired, missed...) is answered by the gateway itself: a message for it
never reaches the PLC again, whatever its seq. The PLC's ring of recent ids (128 per list) is a
second line; the gateway's memory of finished ids is the one that lasts."""

from __future__ import annotations

import asyncio
import time

import zenoh

from gateway import messages as m
from gateway.tests.conftest import fake_plc_rig, target, until

S = 1_000_000_000


def test_messages_for_a_finished_id_never_reach_the_plc(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    a, b = zenoh_pair

    async def body() -> None:
        async with fake_plc_rig(a, b) as rig:
            plc, unit, gw, fates, pub = rig.plc, rig.unit, rig.gw, rig.fates, rig.pub
            t0 = time.monotonic_ns() + 3 * S
            pub.put(m.encode(target(unit, 4001, t0, seq=20)))
            await until(lambda: m.Fate.ACCEPTED in fates.of(4001), 5, "accepted")
            pub.put(m.encode(target(unit, 4001, t0, seq=21, action=m.Action.CANCEL)))
            await until(lambda: m.Fate.CANCELLED in fates.of(4001), 5, "cancelled")
            records = [r for r in plc.stats.results if r[0] == 4001]
            n = len(fates.of(4001))
            # a newer ADD of the finished id: DUPLICATE from the gateway, not final, not sent
            pub.put(m.encode(target(unit, 4001, t0 + 10_000_000, seq=22)))
            # an older message of it: STALE
            pub.put(m.encode(target(unit, 4001, t0, seq=19)))
            # the same seq as the last one seen (the cancel): DUPLICATE
            pub.put(m.encode(target(unit, 4001, t0, seq=21, action=m.Action.CANCEL)))
            await until(lambda: len(fates.of(4001)) == n + 3, 5, "three answers")
            late = fates.of_id(4001)[n:]
            assert [(f.seq, f.fate, f.final) for f in late] == [
                (22, m.Fate.DUPLICATE, False),
                (19, m.Fate.STALE, False),
                (21, m.Fate.DUPLICATE, False),
            ]
            assert late[0].detail == "id already used and finished"
            # a later target answered by the PLC: the messages before it were handled by then
            pub.put(m.encode(target(unit, 4002, t0, seq=23)))
            await until(lambda: m.Fate.ACCEPTED in fates.of(4002), 5, "4002 accepted")
            # no record of the id reached the PLC again
            assert [r for r in plc.stats.results if r[0] == 4001] == records
            assert plc.stats.accepted.get(4001) == 1
            assert gw.counters.duplicate_msgs == 1 and gw.counters.stale_msgs == 2

    asyncio.run(body())
