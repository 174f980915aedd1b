"""How the gateway reads the PLC's answers to its mailbox batches.

- A DUPLICATE answer to a first ADD means the PLC holds the id (from an earlier gateway life,
  for example): the target is in the PLC's list, so a later CANCEL must go to the PLC.
- A result is the pending batch's only when it carries that batch's sequence number: the result
  of the batch before, with the same record count, is not its answer.
"""

from __future__ import annotations

import asyncio
import time

import zenoh

from gateway import messages as m
from gateway.tests.conftest import fake_plc_rig, target, until
from testkit.fake_plc import FakeEntry

S = 1_000_000_000


def test_a_duplicate_answer_to_a_first_add_puts_the_target_in_the_plc(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    a, b = zenoh_pair

    async def body() -> None:
        async with fake_plc_rig(a, b) as rig:
            plc, unit, fates, pub = rig.plc, rig.unit, rig.fates, rig.pub
            tid = 5101
            apply = plc._apply_record

            def held_from_an_earlier_life(
                op: int, li: int, rid: int, fire: int, lane: int, dur: int, t: int
            ) -> int:
                # the PLC already holds this id (written by a gateway before this one): an ADD
                # of it is answered DUPLICATE, the entry stays in its list
                if op == 1 and rid == tid and rid not in plc.lists[li]:
                    plc.lists[li][rid] = FakeEntry(li, fire, lane, dur)
                    return 4
                return apply(op, li, rid, fire, lane, dur, t)

            plc._apply_record = held_from_an_earlier_life  # type: ignore[method-assign]
            t_fire = time.monotonic_ns() + 5 * S
            pub.put(m.encode(target(unit, tid, t_fire, seq=1)))
            await until(lambda: len(fates.of(tid)) >= 1, 5, "answer to the ADD")
            first = fates.of_id(tid)[0]
            assert (first.fate, first.plc_code) == (m.Fate.DUPLICATE, 4)
            assert tid in plc.lists[2]
            pub.put(m.encode(target(unit, tid, t_fire, seq=2, action=m.Action.CANCEL)))
            await until(lambda: m.Fate.CANCELLED in fates.of(tid), 5, "cancelled")
            cancelled = [f for f in fates.of_id(tid) if f.fate == m.Fate.CANCELLED][0]
            # the PLC removed it (its CANCELLED code), it will not fire
            assert cancelled.plc_code == 3 and cancelled.seq == 2
            assert tid not in plc.lists[2]
            assert [r[1] for r in plc.stats.results if r[0] == tid] == [1, 3]  # ADD, CANCEL

    asyncio.run(body())


def test_the_previous_batchs_result_is_not_taken_for_the_pending_one(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    a, b = zenoh_pair

    async def body() -> None:
        async with fake_plc_rig(a, b) as rig:
            plc, unit, gw, fates, pub = rig.plc, rig.unit, rig.gw, rig.fates, rig.pub
            t_fire = time.monotonic_ns() + 5 * S
            pub.put(m.encode(target(unit, 5201, t_fire, seq=1)))
            await until(lambda: m.Fate.ACCEPTED in fates.of(5201), 5, "first target accepted")
            # MbxResult now holds the answer to a batch of one record, ACCEPTED; the next batch
            # of one record is not applied while the mailbox is paused
            plc.mailbox_paused = True
            retries = gw.counters.batch_retries
            pub.put(m.encode(target(unit, 5202, t_fire + S // 10, seq=2)))
            await until(
                lambda: gw.counters.batch_retries > retries or fates.of(5202),
                5,
                "a poll that timed out, or an answer",
            )
            assert fates.of(5202) == [], "an old batch's result taken for the pending one"
            assert 5202 not in plc.lists[2]
            plc.mailbox_paused = False
            await until(lambda: m.Fate.ACCEPTED in fates.of(5202), 5, "second target accepted")
            assert plc.stats.accepted.get(5202) == 1 and 5202 in plc.lists[2]

    asyncio.run(body())
