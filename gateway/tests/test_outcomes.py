"""The outcome ring's decoding and bookkeeping (gateway/outcomes.py), without a PLC: a model of
F_OutcomeAppend writes the words, the reader takes what is new, counts what it lost, follows
the count over its 2^32 wrap and starts again after a PLC restart. The layout is checked against
the real application (its constants and the register map) and the fake PLC."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from gateway import messages as m
from gateway.outcomes import (
    COUNT_MODULUS,
    ENTRY_WORDS,
    HEADER_WORDS,
    OC_CLEARED,
    OC_FIRED,
    OC_MISSED,
    Outcome,
    OutcomeReader,
    OutcomeRingError,
    OutcomeTracker,
    decode_ring,
    outcome_pc_ns,
    ring_size,
)
from plclink.plcmap import OUTCOME_RING, int_to_words
from testkit.fake_plc import FakePlc

SIZE = 15


class RingModel:
    """What F_OutcomeAppend does to the ring words (plc/st_src/app/POUs/Functions)."""

    def __init__(self, size: int = SIZE, count: int = 0) -> None:
        self.size = size
        self.words = [0] * (HEADER_WORDS + size * ENTRY_WORDS)
        self.count = count
        self.next = 0
        self.words[0:2] = int_to_words(count, 2)

    def append(self, code: int, lst: int, tid: int, plc_us: int) -> None:
        base = HEADER_WORDS + self.next * ENTRY_WORDS
        self.words[base : base + ENTRY_WORDS] = [
            code, lst, *int_to_words(tid, 2), *int_to_words(plc_us, 4)
        ]  # fmt: skip
        self.count = (self.count + 1) % COUNT_MODULUS
        self.next = (self.next + 1) % self.size
        self.words[0:3] = [*int_to_words(self.count, 2), self.next]

    def fire(self, ids: range, code: int = OC_FIRED) -> None:
        for tid in ids:
            self.append(code, 2, tid, 1_000_000 + tid)


def ids(outcomes: list[Outcome]) -> list[int]:
    return [o.target_id for o in outcomes]


def test_decode_one_entry() -> None:
    ring = RingModel()
    ring.append(OC_MISSED, 1, 0x12345678, -5)  # ids are UDINT, times LINT (two's complement)
    snap = decode_ring(ring.words, SIZE)
    assert (snap.count, snap.next_entry) == (1, 1)
    assert snap.entries[0] == (OC_MISSED, 1, 0x12345678, -5)
    reader = OutcomeReader(SIZE)
    reader.reset()  # as after a (re)start of the PLC: count from 0
    (o,) = reader.take(ring.words)
    assert o == Outcome(1, OC_MISSED, 1, 0x12345678, -5)
    assert o.fate is m.Fate.MISSED and "rear_stamp" in o.detail and "-5 us" in o.detail


def test_new_entries_once_oldest_first_across_the_ring_end() -> None:
    ring = RingModel()
    reader = OutcomeReader(SIZE)
    assert reader.take(ring.words) == []  # first read: empty ring
    ring.fire(range(1, 11))
    assert ids(reader.take(ring.words)) == list(range(1, 11))
    assert reader.take(ring.words) == []  # nothing new: nothing again
    ring.fire(range(11, 24))  # 13 more: entries 10..14, then 0..7 (the ring wrapped)
    got = reader.take(ring.words)
    assert ids(got) == list(range(11, 24))
    assert [o.seq for o in got] == list(range(11, 24))
    assert all(o.fate is m.Fate.FIRED and o.plc_us == 1_000_000 + o.target_id for o in got)
    assert (reader.taken, reader.lost) == (23, 0)


def test_exactly_a_full_ring_is_not_a_loss() -> None:
    ring = RingModel()
    reader = OutcomeReader(SIZE)
    reader.take(ring.words)
    ring.fire(range(1, SIZE + 1))
    assert ids(reader.take(ring.words)) == list(range(1, SIZE + 1))
    assert reader.lost == 0


def test_a_reader_more_than_the_ring_behind_counts_and_logs_the_lost(
    caplog: pytest.LogCaptureFixture,
) -> None:
    ring = RingModel()
    reader = OutcomeReader(SIZE)
    reader.take(ring.words)
    ring.fire(range(1, 41))  # 40 outcomes between two reads: the first 25 were overwritten
    with caplog.at_level("WARNING"):
        got = reader.take(ring.words)
    assert ids(got) == list(range(26, 41))
    assert [o.seq for o in got] == list(range(26, 41))
    assert reader.lost == 25
    assert "25 outcomes overwritten" in caplog.text
    ring.fire(range(41, 43))
    assert ids(reader.take(ring.words)) == [41, 42]
    assert reader.lost == 25


def test_the_count_wraps_at_2_to_the_32() -> None:
    ring = RingModel(count=COUNT_MODULUS - 3)
    reader = OutcomeReader(SIZE)
    reader.take(ring.words)  # first read: the ring's (empty) entries are old ones
    ring.fire(range(1, 8))  # count 2^32 - 3 -> 4
    got = reader.take(ring.words)
    assert ids(got) == list(range(1, 8))
    assert [o.seq for o in got] == [COUNT_MODULUS - 2, COUNT_MODULUS - 1, 0, 1, 2, 3, 4]
    assert reader.lost == 0
    ring.fire(range(8, 8 + SIZE + 5))  # behind by more than the ring, across no wrap
    assert len(reader.take(ring.words)) == SIZE and reader.lost == 5


def test_first_read_takes_what_the_ring_holds_and_loses_nothing() -> None:
    ring = RingModel()
    ring.fire(range(1, 101))  # the PLC ran before this gateway started
    reader = OutcomeReader(SIZE)
    assert ids(reader.take(ring.words)) == list(range(86, 101))
    assert reader.lost == 0


def test_plc_restart_resets_the_reader() -> None:
    old = RingModel()
    old.fire(range(1, 50))
    reader = OutcomeReader(SIZE)
    reader.take(old.words)
    new = RingModel()  # the PLC restarted: memory 0, count from 0
    new.fire(range(500, 503))
    reader.reset()
    assert ids(reader.take(new.words)) == [500, 501, 502]
    assert reader.lost == 0


def test_a_count_that_went_back_is_a_restart_not_a_huge_loss() -> None:
    old = RingModel()
    old.fire(range(1, 50))
    reader = OutcomeReader(SIZE)
    reader.take(old.words)
    new = RingModel()
    new.fire(range(500, 503))  # read before the gateway noticed the restart
    assert ids(reader.take(new.words)) == [500, 501, 502]
    assert reader.lost == 0
    new.fire(range(503, 505))
    assert ids(reader.take(new.words)) == [503, 504]


@pytest.mark.parametrize(
    ("words", "size"),
    [([0] * (HEADER_WORDS + SIZE * ENTRY_WORDS - 1), SIZE), ([0, 0, SIZE] + [0] * 120, SIZE)],
)
def test_bad_words_are_refused(words: list[int], size: int) -> None:
    with pytest.raises(OutcomeRingError):
        decode_ring(words, size)


def test_ring_size_from_the_register_count() -> None:
    assert ring_size(HEADER_WORDS + 15 * ENTRY_WORDS) == 15
    with pytest.raises(OutcomeRingError):
        ring_size(HEADER_WORDS + 15 * ENTRY_WORDS + 1)
    with pytest.raises(OutcomeRingError):
        OutcomeTracker(0, HEADER_WORDS + 16 * ENTRY_WORDS)  # 131 words: not one FC3


@dataclass
class Tgt:
    inflight: bool = False


def test_tracker_reports_tracked_ids_waits_for_inflight_and_resets_per_epoch() -> None:
    ring = RingModel()
    tr = OutcomeTracker(100, len(ring.words))
    assert tr.block == (100, len(ring.words))
    targets = {1: Tgt(), 2: Tgt(inflight=True), 3: Tgt()}
    assert tr.take(ring.words, 0, targets) == []
    ring.fire(range(1, 5))  # id 4 is not tracked (finished, or another gateway's)
    got = tr.take(ring.words, 0, targets)
    assert [(o.target_id, t) for t, o in got] == [(1, targets[1]), (3, targets[3])]
    assert tr.unmatched == 1
    # id 2's mailbox record is in flight: its outcome waits for the answer, then comes
    assert tr.take(ring.words, 0, targets) == []
    targets[2].inflight = False
    got = tr.take(ring.words, 0, targets)
    assert [o.target_id for _, o in got] == [2]
    assert tr.take(ring.words, 0, targets) == []  # each once
    # a PLC restart (the gateway's epoch): the new life's ring from its start
    new = RingModel()
    new.fire(range(10, 12), code=OC_CLEARED)
    targets = {10: Tgt(), 11: Tgt()}
    got = tr.take(new.words, 1, targets)
    assert [(o.target_id, o.fate) for _, o in got] == [(10, m.Fate.CLEARED), (11, m.Fate.CLEARED)]
    assert tr.reader.lost == 0


def test_tracker_ignores_a_bad_read() -> None:
    tr = OutcomeTracker(0, HEADER_WORDS + SIZE * ENTRY_WORDS)
    words = [0, 1, SIZE + 3] + [0] * (SIZE * ENTRY_WORDS)
    assert tr.take(words, 0, {}) == [] and tr.bad_reads == 1


def test_outcome_time_on_the_pc_clock() -> None:
    from clocksync.estimator import ClockEstimate

    est = ClockEstimate(True, 5_000_000.0, 0.0, 10.0, 10, 10, 0, 0)
    o = Outcome(1, OC_FIRED, 0, 7, 5_000_123)
    assert outcome_pc_ns(o, est) == 123_000
    assert outcome_pc_ns(o, ClockEstimate(False, 0.0, 0.0, 1e9, 0, 0, 0, 0)) is None


def test_layout_agrees_with_the_application_and_the_fake() -> None:
    """HEADER_WORDS, ENTRY_WORDS and the E_TargetOutcome codes are those of the ST program."""
    from gateway.tests.conftest import softplc_map
    from hmi.names import load_enum
    from testkit.appdriver import load_app

    rt = load_app().rt
    assert rt.get("OutcomeHeaderWords") == HEADER_WORDS
    assert rt.get("OutcomeEntryWords") == ENTRY_WORDS
    tr = OutcomeTracker.for_map(softplc_map())
    assert tr is not None and tr.reader.size == rt.get("OutcomeRingSize")
    codes = {v: name for v, name in load_enum("E_TargetOutcome").items()}
    assert codes == {
        0: "OC_NONE",
        OC_FIRED: "OC_FIRED",
        OC_MISSED: "OC_MISSED",
        OC_CLEARED: "OC_CLEARED",
    }
    fake = FakePlc()
    assert OUTCOME_RING in fake.map.regs
    ftr = OutcomeTracker.for_map(fake.map)
    assert ftr is not None and ftr.reader.size == rt.get("OutcomeRingSize")
