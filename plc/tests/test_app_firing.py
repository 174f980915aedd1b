"""Firing on the PLC clock, retries, UPDATE / CANCEL, LATE / FULL, busy windows, counters.

Every batch goes through MbxRequest as the gateway writes it (testkit.appdriver), every result
is read back from MbxResult, every shot is seen on the coil outputs.
"""

from __future__ import annotations

from testkit.appdriver import (
    ACCEPTED,
    BUSY,
    CANCELLED,
    CMD_MANUAL,
    CMD_SAFE,
    DUPLICATE,
    FRONT,
    FULL,
    INVALID,
    LATE,
    NOT_AUTO,
    OC_CLEARED,
    OC_FIRED,
    OC_MISSED,
    REAR,
    SPRAY,
    UPDATED,
    AppPlc,
    add,
    cancel,
    update,
)

SCAN_US = 1000  # TaskIntervalUs (test_params.py checks it against the configuration)
EXTEND_US = 40_000  # CylExtendDefaultMs
RETRACT_US = 40_000  # CylRetractDefaultMs
MIN_OFF_US = 20_000  # NozzleMinOffDefaultMs
TOLERANCE_US = 3000  # FireToleranceUs


def _fire_scan(plc: AppPlc, valve: str, index: int, limit: int) -> int:
    """Scan until output ``valve[index]`` switches on; return the PLC clock of that scan."""
    outputs = plc.cylinders if valve == "CylinderValve" else plc.nozzles
    assert not outputs()[index]
    plc.scan_until(lambda: outputs()[index], limit)
    return plc.clock_us()


def test_fires_in_the_first_scan_at_fire_time_minus_lead(auto: AppPlc) -> None:
    auto.write("LeadTimeUs", [12_345, 0, 7_500])
    now = auto.clock_us()
    fire_front = now + 100_500  # not on a scan boundary
    fire_spray = now + 150_000
    res = auto.transact([add(FRONT, 101, fire_front, 3), add(SPRAY, 102, fire_spray, 8, 35)])
    assert res == [ACCEPTED, ACCEPTED]

    t = _fire_scan(auto, "CylinderValve", 3, 200)
    trigger = fire_front - 12_345
    assert trigger <= t < trigger + SCAN_US, (t, trigger)
    assert auto.read("LastFireId")[FRONT] == 101
    assert auto.read("LastFireUs")[FRONT] == t
    assert sum(auto.cylinders()) == 1

    t2 = _fire_scan(auto, "NozzleValve", 8, 200)
    trigger2 = fire_spray - 7_500
    assert trigger2 <= t2 < trigger2 + SCAN_US
    # the nozzle stays on for the target's duration, then off
    on_scans = auto.scan_until(lambda: not auto.nozzles()[8], 100)
    assert on_scans * SCAN_US == 35_000
    shots = auto.read("ShotCount")
    assert shots[3] == 1 and shots[18 + 8] == 1 and sum(shots) == 2
    assert auto.counters(FRONT)["fired"] == 1 and auto.counters(SPRAY)["fired"] == 1


def test_cylinder_extends_for_the_extend_time_then_retracts(auto: AppPlc) -> None:
    auto.write("CylExtendMs", [25, 60])
    now = auto.clock_us()
    assert auto.transact([add(REAR, 5, now + 20_000, 0)]) == [ACCEPTED]
    _fire_scan(auto, "CylinderValve", 9, 50)
    on_scans = auto.scan_until(lambda: not auto.cylinders()[9], 200)
    assert on_scans * SCAN_US == 60_000  # the rear rank's extend time


def test_lead_time_is_clamped(auto: AppPlc) -> None:
    auto.write("LeadTimeUs", [10_000_000, -5, 40_000])
    auto.scan(1)
    assert auto.read("LeadTimeAppliedUs") == [100_000, 0, 40_000]


def test_retried_batch_is_applied_once_and_never_fires_twice(auto: AppPlc) -> None:
    now = auto.clock_us()
    records = [add(FRONT, 7, now + 30_000, 2)]
    seq = auto.send(records)
    auto.scan(1)
    assert auto.read("MbxResult")[:3] == [seq, 1, ACCEPTED]
    # the gateway did not see the answer and writes the same batch again, several times
    for _ in range(5):
        auto.send(records, sequence=seq)
        auto.scan(1)
    assert auto.pending()[FRONT] == 1
    assert auto.counters(FRONT)["accepted"] == 1
    _fire_scan(auto, "CylinderValve", 2, 100)
    auto.scan(200)
    # a retry in a new batch after the shot: DUPLICATE, no second shot
    assert auto.transact(records) == [DUPLICATE]
    auto.scan(100)
    assert auto.read("ShotCount")[2] == 1
    assert auto.counters(FRONT)["fired"] == 1


def test_sequence_0_is_an_empty_mailbox_never_applied(auto: AppPlc) -> None:
    # after a batch, a request with sequence 0 (even with records in it) is not applied: the
    # results keep the last batch, nothing is added
    now = auto.clock_us()
    seq = auto.send([add(FRONT, 8, now + 500_000, 1)])
    auto.scan(1)
    assert auto.read("MbxResult")[:3] == [seq, 1, ACCEPTED]
    auto.send([add(FRONT, 9, now + 600_000, 2)], sequence=0)
    auto.scan(2)
    assert auto.read("MbxResult")[:3] == [seq, 1, ACCEPTED]
    assert auto.pending()[FRONT] == 1
    assert auto.counters(FRONT)["accepted"] == 1


def test_add_of_a_pending_id(auto: AppPlc) -> None:
    now = auto.clock_us()
    assert auto.transact([add(SPRAY, 9, now + 500_000, 4, 30)]) == [ACCEPTED]
    res = auto.transact([add(SPRAY, 9, now + 500_000, 4, 30), add(SPRAY, 9, now + 600_000, 4, 30)])
    assert res == [DUPLICATE, INVALID]  # same content; same id with other content
    assert auto.pending()[SPRAY] == 1


def test_update_moves_and_cancel_removes(auto: AppPlc) -> None:
    now = auto.clock_us()
    res = auto.transact([add(FRONT, 1, now + 200_000, 0), add(FRONT, 2, now + 60_000, 1)])
    assert res == [ACCEPTED, ACCEPTED]
    # a small correction on the same lane does not collide with the target's own busy window
    assert auto.transact([update(FRONT, 1, now + 205_000, 0)]) == [UPDATED]
    # a move into another target's window is refused and leaves the target where it was
    assert auto.transact([update(FRONT, 1, now + 70_000, 1)]) == [BUSY]
    res = auto.transact(
        [update(FRONT, 1, now + 50_000, 5), cancel(FRONT, 2), update(FRONT, 3, now + 90_000, 1)]
    )
    assert res == [UPDATED, CANCELLED, INVALID]  # unknown id
    t = _fire_scan(auto, "CylinderValve", 5, 100)  # the new lane, at the new time
    assert now + 50_000 <= t < now + 50_000 + SCAN_US
    auto.scan(250)
    shots = auto.read("ShotCount")
    assert shots[0] == 0 and shots[1] == 0 and shots[5] == 1  # old lane never, cancelled never
    assert auto.transact([cancel(FRONT, 2), update(FRONT, 1, now + 400_000, 5)]) == [
        DUPLICATE,
        DUPLICATE,
    ]
    c = auto.counters(FRONT)
    assert (c["accepted"], c["updated"], c["cancelled"], c["fired"]) == (2, 2, 1, 1)
    assert c["rejected"] == 4  # BUSY, INVALID (unknown id), 2 x DUPLICATE


def test_late_and_full(auto: AppPlc) -> None:
    auto.write("LeadTimeUs", [0, 0, 20_000])
    now = auto.clock_us()
    # fire time already past; fire time minus lead already past
    assert auto.transact([add(FRONT, 50, now - 1, 0), add(SPRAY, 51, now + 10_000, 0, 20)]) == [
        LATE,
        LATE,
    ]
    # 64 targets fill the rear list (5 batches of 12 and one of 4), the 65th is FULL
    ids = iter(range(1000, 2000))
    batch = []
    for i in range(64):
        batch.append(add(REAR, next(ids), now + 1_000_000 + i * 100_000, i % 9))
        if len(batch) == 12 or i == 63:
            assert auto.transact(batch) == [ACCEPTED] * len(batch)
            batch = []
    assert auto.pending()[REAR] == 64
    assert auto.transact([add(REAR, 5000, now + 500_000, 4)]) == [FULL]
    assert auto.pending()[REAR] == 64
    assert auto.counters(REAR)["rejected"] == 1 and auto.counters(REAR)["accepted"] == 64
    assert auto.counters(FRONT)["late"] == 1 and auto.counters(SPRAY)["late"] == 1


def test_invalid_records(auto: AppPlc) -> None:
    now = auto.clock_us()
    res = auto.transact(
        [
            add(FRONT, 60, now + 100_000, 9),  # lane out of range
            add(3, 61, now + 100_000, 0),  # list out of range
            add(SPRAY, 62, now + 100_000, 0, 0),  # spray without duration
            add(SPRAY, 63, now + 100_000, 0, 1000),  # longer than SprayMaxMs
            add(FRONT, 0, now + 100_000, 0),  # id 0
            add(FRONT, 64, now + 60_000_000, 0),  # beyond the horizon
        ]
    )
    assert res == [INVALID] * 6
    bad = auto.send([add(FRONT, 65, now + 100_000, 0)] * 12)
    auto.write("MbxRequest", 13, index=1)  # count above 12
    auto.scan(1)
    assert auto.read("MbxResult")[:2] == [bad, 13]
    assert auto.read("MbxResult")[2:] == [INVALID] * 12
    assert sum(auto.pending()) == 0


def test_cylinder_busy_windows(auto: AppPlc) -> None:
    now = auto.clock_us()
    t0 = now + 200_000
    res = auto.transact(
        [
            add(FRONT, 1, t0, 4),
            add(FRONT, 2, t0 + EXTEND_US + RETRACT_US - 1, 4),  # inside the first shot's window
            add(FRONT, 3, t0 - EXTEND_US - RETRACT_US + 1, 4),  # its window covers the first shot
            add(REAR, 2, t0 + EXTEND_US + RETRACT_US - 1, 4),  # routed to the other rank
            add(FRONT, 4, t0 + EXTEND_US + RETRACT_US, 4),  # just after the window
        ]
    )
    assert res == [ACCEPTED, BUSY, BUSY, ACCEPTED, ACCEPTED]
    t = _fire_scan(auto, "CylinderValve", 4, 300)
    # while the cylinder runs, a target inside its window is answered BUSY
    assert auto.transact([add(FRONT, 5, t + 30_000, 4)]) == [BUSY]
    auto.scan(300)
    assert auto.read("ShotCount")[4] == 2 and auto.read("ShotCount")[9 + 4] == 1
    assert auto.counters(FRONT)["missed"] == 0


def test_nozzle_minimum_off_time(auto: AppPlc) -> None:
    now = auto.clock_us()
    t0 = now + 100_000
    res = auto.transact(
        [
            add(SPRAY, 1, t0, 2, 30),
            add(SPRAY, 2, t0 + 30_000 + MIN_OFF_US - 1, 2, 30),
            add(SPRAY, 3, t0 + 30_000 + MIN_OFF_US, 2, 30),
        ]
    )
    assert res == [ACCEPTED, BUSY, ACCEPTED]
    auto.scan(200)
    assert auto.read("ShotCount")[18 + 2] == 2


def test_target_missed_when_the_cylinder_is_slower_than_predicted(auto: AppPlc) -> None:
    # cylinder 6 waits for its retracted sensor; the sensor comes late, so a target that was
    # predictable as free (after extend + retract) finds the cylinder busy: MISSED, never fired late
    auto.write("CylSensorMask", 1 << 6)
    auto.set_input("CylRetracted", True, index=6)
    now = auto.clock_us()
    t0 = now + 50_000
    t1 = t0 + EXTEND_US + RETRACT_US + 10_000
    assert auto.transact([add(FRONT, 1, t0, 6), add(FRONT, 2, t1, 6)]) == [ACCEPTED, ACCEPTED]
    _fire_scan(auto, "CylinderValve", 6, 100)
    auto.set_input("CylRetracted", False, index=6)  # the bolt leaves the sensor
    auto.scan_until(lambda: not auto.cylinders()[6], 100)
    on_after = []
    for _ in range(t1 - t0):  # well past t1 + tolerance, sensor still not retracted (< timeout)
        if auto.clock_us() > t1 + TOLERANCE_US + 100_000:
            break
        auto.scan(1)
        on_after.append(auto.cylinders()[6])
    assert not any(on_after)
    assert auto.counters(FRONT)["missed"] == 1 and auto.counters(FRONT)["fired"] == 1
    assert auto.read("ShotCount")[6] == 1
    auto.set_input("CylRetracted", True, index=6)
    auto.scan(2)
    assert auto.mode() == 1  # sensor answered before its timeout: no fault


def test_targets_missed_after_a_mode_change(auto: AppPlc) -> None:
    now = auto.clock_us()
    assert auto.transact([add(SPRAY, 11, now + 50_000, 1, 20)]) == [ACCEPTED]
    auto.set_input("MachineStopped", True)
    auto.command(4)  # MANUAL: targets do not fire
    assert auto.mode() == 2
    assert auto.transact([add(SPRAY, 12, now + 80_000, 1, 20)]) == [NOT_AUTO]
    seen_on = False
    for _ in range(100):
        auto.scan(1)
        seen_on |= auto.nozzles()[1]
    assert not seen_on
    c = auto.counters(SPRAY)
    assert (c["missed"], c["fired"], c["rejected"]) == (1, 0, 1)
    assert auto.pending()[SPRAY] == 0


def test_all_counters(auto: AppPlc) -> None:
    now = auto.clock_us()
    auto.transact(
        [
            add(FRONT, 1, now + 20_000, 0),
            add(FRONT, 2, now + 40_000, 1),
            add(FRONT, 3, now + 60_000, 2),
            add(FRONT, 4, now - 5000, 3),  # late
            add(FRONT, 5, now + 20_000, 0),  # busy
        ]
    )
    auto.transact([update(FRONT, 2, now + 45_000, 1), cancel(FRONT, 3)])
    auto.scan(100)
    # id 1 and 2 fired; nothing missed yet
    expected = {
        "accepted": 3,
        "updated": 1,
        "cancelled": 1,
        "fired": 2,
        "missed": 0,
        "late": 1,
        "rejected": 1,
    }
    assert auto.counters(FRONT) == expected
    assert auto.counters(REAR) == dict.fromkeys(expected, 0)
    assert auto.pending() == [0, 0, 0]


def test_never_fired_late_after_an_overrun(auto: AppPlc) -> None:
    # a long scan (here: the PLC clock jumps 10 ms between two scans) passes the trigger time by
    # more than the tolerance: the target is MISSED, never fired late; one within it still fires
    now = auto.clock_us()
    res = auto.transact([add(FRONT, 1, now + 5_000, 0), add(FRONT, 2, now + 12_000, 1)])
    assert res == [ACCEPTED, ACCEPTED]
    auto.rt.set_clock(offset_us=10_000)
    auto.scan(1)
    t = auto.clock_us()
    assert t - (now + 5_000) > TOLERANCE_US
    assert not auto.cylinders()[0]
    assert auto.counters(FRONT)["missed"] == 1
    assert auto.cylinders()[1]  # id 2 became due in the same scan: fired
    auto.scan(100)
    assert auto.counters(FRONT)["fired"] == 1
    assert auto.read("ShotCount")[0] == 0 and auto.read("ShotCount")[1] == 1


def test_outcome_ring_reports_fired_missed_and_cleared_by_id(auto: AppPlc) -> None:
    """Every target that leaves a list by firing, by MISSED or by a SAFE clear appears once in
    OutcomeRing with its id, list and the PLC clock of that scan; a CANCEL (answered in the
    mailbox) does not."""
    assert auto.outcomes() == (0, [])
    now = auto.clock_us()
    res = auto.transact(
        [
            add(SPRAY, 501, now + 20_000, 2, 20),
            add(FRONT, 502, now + 30_000, 4),
            add(REAR, 503, now + 40_000, 5),
            add(REAR, 504, now + 900_000, 6),
            add(SPRAY, 505, now + 900_000, 7, 20),
        ]
    )
    assert res == [ACCEPTED] * 5
    t_spray = _fire_scan(auto, "NozzleValve", 2, 100)
    t_front = _fire_scan(auto, "CylinderValve", 4, 100)
    assert auto.outcomes() == (
        2,
        [(OC_FIRED, SPRAY, 501, t_spray), (OC_FIRED, FRONT, 502, t_front)],
    )
    assert auto.transact([cancel(REAR, 503)]) == [CANCELLED]
    # MANUAL: a due target cannot fire; FireToleranceUs after its trigger it is MISSED
    auto.write("LeadTimeUs", [0, 0, 0])
    now = auto.clock_us()
    assert auto.transact([add(FRONT, 506, now + 30_000, 0)]) == [ACCEPTED]
    auto.command(CMD_MANUAL)
    assert auto.mode() == 2
    auto.scan_until(lambda: auto.outcomes()[0] == 3, 100)
    total, entries = auto.outcomes()
    code, lst, tid, t_missed = entries[-1]
    assert (code, lst, tid) == (OC_MISSED, FRONT, 506)
    assert now + 30_000 + TOLERANCE_US < t_missed <= now + 30_000 + TOLERANCE_US + SCAN_US
    # SAFE: every pending target CLEARED, in the scan that went SAFE
    auto.write("CommandWord", CMD_SAFE)
    auto.scan(1)
    t_safe = auto.clock_us()
    assert auto.mode() == 0
    total, entries = auto.outcomes()
    assert total == 5
    assert sorted(entries[3:]) == [
        (OC_CLEARED, REAR, 504, t_safe),
        (OC_CLEARED, SPRAY, 505, t_safe),
    ]
    c = auto.counters(REAR)
    assert (c["fired"], c["missed"], c["cancelled"]) == (0, 1, 1)  # a clear counts as missed
    assert [e[2] for e in entries] == [501, 502, 506, 504, 505]  # no id twice, no cancelled one


def test_outcome_ring_keeps_the_newest_and_counts_all(auto: AppPlc) -> None:
    """More outcomes than the ring holds: the count goes on, the ring keeps the newest
    OutcomeRingSize, oldest first from the entry written next."""
    size = auto.rt.get("OutcomeRingSize")
    now = auto.clock_us()
    n = 0
    for burst in range(3):  # 3 x 9 nozzles, each 30 ms apart: 27 fired
        t = now + 10_000 + burst * 30_000
        records = [add(SPRAY, 600 + n + k, t, k, 5) for k in range(9)]
        assert auto.transact(records) == [ACCEPTED] * 9
        n += 9
    auto.scan_until(lambda: auto.outcomes()[0] == n, 200)
    total, entries = auto.outcomes()
    assert total == n > size
    assert len(entries) == size
    assert [e[2] for e in entries] == list(range(600 + n - size, 600 + n))
    assert all(e[0] == OC_FIRED and e[1] == SPRAY for e in entries)
    assert auto.read("OutcomeRing")[2] == n % size
