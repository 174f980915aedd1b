"""The PLC's target outcomes (``OutcomeRing``): which target fired, was missed or was cleared.

Whenever a target leaves one of the PLC's lists by firing, by MISSED or by a SAFE clear, the PLC
appends (outcome, list, id, PLC time) to a ring of ``OutcomeRingSize`` entries and counts the
outcomes since it started (docs/plc-interface.md, "Outcome ring"). The whole ring is one FC3
read, so every read is a consistent snapshot. This module is the pure part of reading it:

- :func:`decode_ring`: the words as the count, the entry written next and the entries;
- :class:`OutcomeReader`: the count seen last; the entries new since then, oldest first; the
  outcomes overwritten before they could be read (``lost``, counted and logged);
- :class:`OutcomeTracker`: the reader of one gateway, reset at every PLC restart (the gateway's
  epoch), and which outcomes can be reported now: one of a target whose mailbox record is in
  flight waits until the PLC's answer to that record is in, so the answer comes first.

The gateway turns each outcome into the final fate ``fired``, ``missed`` or ``cleared`` of its
target (gateway/core.py, ``_poll_outcomes``), timed by :func:`outcome_pc_ns`.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, TypeVar

from gateway import messages as m
from plc.interface import OUTCOME_ENTRY_WORDS, OUTCOME_HEADER_WORDS, TargetOutcome
from plclink.plcmap import OUTCOME_RING, PlcMapError, words_to_int

if TYPE_CHECKING:
    from clocksync.estimator import ClockEstimate
    from plclink.plcmap import PlcMap

logger = logging.getLogger(__name__)

HEADER_WORDS = OUTCOME_HEADER_WORDS
"""Outcomes since start (UDINT, 2 words, high first), entry written next (``OutcomeHeaderWords``)."""
ENTRY_WORDS = OUTCOME_ENTRY_WORDS
"""Outcome code, list, id (2 words), PLC time us (4 words) (``OutcomeEntryWords``)."""
COUNT_MODULUS = 1 << 32
"""The PLC's count is a UDINT: it wraps to 0."""
FC3_MAX_WORDS = 125

OC_NONE, OC_FIRED, OC_MISSED, OC_CLEARED = (
    TargetOutcome.NONE,
    TargetOutcome.FIRED,
    TargetOutcome.MISSED,
    TargetOutcome.CLEARED,
)
"""E_TargetOutcome codes (``plc.interface.TargetOutcome``, from the ST)."""
OUTCOME_FATE: dict[int, m.Fate] = {
    OC_FIRED: m.Fate.FIRED,
    OC_MISSED: m.Fate.MISSED,
    OC_CLEARED: m.Fate.CLEARED,
}
LIST_NAMES = {i: lst.value for lst, i in m.LIST_INDEX.items()}


class OutcomeRingError(ValueError):
    """Words that are not an outcome ring of the expected size."""


@dataclass(frozen=True)
class Outcome:
    """One entry of the ring: how target ``target_id`` left list ``list_index``."""

    seq: int  # number of this outcome since the PLC started, 1-based, modulo 2^32
    code: int  # E_TargetOutcome
    list_index: int
    target_id: int
    plc_us: int  # PLC clock of the scan in which it left its list

    @property
    def fate(self) -> m.Fate | None:
        """``fired``, ``missed`` or ``cleared``; None for a code this gateway does not know."""
        return OUTCOME_FATE.get(self.code)

    @property
    def detail(self) -> str:
        name = LIST_NAMES.get(self.list_index, f"list {self.list_index}")
        what = self.fate.value if self.fate is not None else f"outcome {self.code}"
        return f"PLC: {what} ({name}) at PLC clock {self.plc_us} us"


@dataclass(frozen=True)
class RingSnapshot:
    count: int  # outcomes since the PLC started (modulo 2^32)
    next_entry: int  # entry the PLC writes next: the newest is the one before
    entries: list[tuple[int, int, int, int]]  # per entry: code, list, id, PLC us


def ring_size(words: int) -> int:
    """Entries of a ring of ``words`` registers; raises :class:`OutcomeRingError`."""
    size, rest = divmod(words - HEADER_WORDS, ENTRY_WORDS)
    if size < 1 or rest:
        raise OutcomeRingError(
            f"{OUTCOME_RING}: {words} words is not {HEADER_WORDS} + n * {ENTRY_WORDS}"
        )
    return size


def decode_ring(words: Sequence[int], size: int) -> RingSnapshot:
    """The words of the ring (``HEADER_WORDS + size * ENTRY_WORDS``, as read)."""
    if len(words) != HEADER_WORDS + size * ENTRY_WORDS:
        raise OutcomeRingError(
            f"{OUTCOME_RING}: {len(words)} words, expected {HEADER_WORDS + size * ENTRY_WORDS}"
        )
    count = words_to_int(words[0:2], False)
    next_entry = int(words[2])
    if not 0 <= next_entry < size:
        raise OutcomeRingError(
            f"{OUTCOME_RING}: entry written next {next_entry} outside 0..{size - 1}"
        )
    entries = []
    for e in range(size):
        w = words[HEADER_WORDS + e * ENTRY_WORDS : HEADER_WORDS + (e + 1) * ENTRY_WORDS]
        entries.append(
            (int(w[0]), int(w[1]), words_to_int(w[2:4], False), words_to_int(w[4:8], True))
        )
    return RingSnapshot(count, next_entry, entries)


class OutcomeReader:
    """The entries of successive reads of the ring that are new, each once, oldest first.

    ``last`` is the count at the previous read (None before the first). ``count - last`` (modulo
    2^32) outcomes happened since; the ring holds the newest ``size`` of them, so more than that
    were partly overwritten unread: ``lost``. The first read takes what the ring holds and counts
    nothing lost (it may hold outcomes of an earlier gateway's targets, which the gateway does
    not know). A count that went back means the PLC restarted (its memory starts at 0): the
    read is taken as a first one.
    """

    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError(f"ring of {size} entries")
        self.size = size
        self.last: int | None = None
        self.taken = 0  # outcomes returned
        self.lost = 0  # outcomes overwritten before a read saw them

    def reset(self) -> None:
        """The PLC restarted: its count starts again from 0."""
        self.last = 0

    def take(self, words: Sequence[int]) -> list[Outcome]:
        """The outcomes new in this read of the ring (raises :class:`OutcomeRingError`)."""
        snap = decode_ring(words, self.size)
        if self.last is None:
            new, lost = min(snap.count, self.size), 0
        else:
            new = (snap.count - self.last) % COUNT_MODULUS
            if new >= COUNT_MODULUS // 2:
                logger.warning(
                    "%s: the count went back from %d to %d: the PLC restarted",
                    OUTCOME_RING,
                    self.last,
                    snap.count,
                )
                new, lost = min(snap.count, self.size), 0
            else:
                lost = max(0, new - self.size)
        self.last = snap.count
        if lost:
            self.lost += lost
            logger.warning(
                "%s: %d outcomes overwritten before they were read (%d lost so far); the "
                "ring holds %d: their targets keep their last fate",
                OUTCOME_RING,
                lost,
                self.lost,
                self.size,
            )
        kept = min(new, self.size)
        out = []
        for k in range(kept):
            e = (snap.next_entry - kept + k) % self.size
            code, lst, tid, plc_us = snap.entries[e]
            seq = (snap.count - kept + k + 1) % COUNT_MODULUS
            out.append(Outcome(seq, code, lst, tid, plc_us))
        self.taken += len(out)
        return out


class _Target(Protocol):
    inflight: bool


T = TypeVar("T", bound=_Target)


class OutcomeTracker:
    """One gateway's reader of the ring: ``block`` is the (address, count) of its FC3 read."""

    def __init__(self, address: int, words: int) -> None:
        if words > FC3_MAX_WORDS:
            raise OutcomeRingError(
                f"{OUTCOME_RING}: {words} words do not fit one FC3 read ({FC3_MAX_WORDS})"
            )
        self.block = (address, words)
        self.reader = OutcomeReader(ring_size(words))
        self.epoch = 0
        self.unmatched = 0  # outcomes of ids the gateway does not track (finished, or not its)
        self.bad_reads = 0
        self._waiting: dict[int, Outcome] = {}

    @classmethod
    def for_map(cls, pmap: PlcMap) -> OutcomeTracker | None:
        """The tracker of the PLC program's ring; None (logged) when the program has none."""
        reg = pmap.regs.get(OUTCOME_RING)
        if reg is None:
            logger.info(
                "%s: the PLC program has no %s: no fired/missed fates", pmap.source, OUTCOME_RING
            )
            return None
        if reg.words != 1:
            raise PlcMapError(f"{pmap.source}: {OUTCOME_RING} must be an array of WORD")
        return cls(reg.address, reg.length)

    def take(
        self, words: Sequence[int], epoch: int, targets: Mapping[int, T]
    ) -> list[tuple[T, Outcome]]:
        """The outcomes to report now, with their targets, from one read of the ring.

        ``epoch`` is the gateway's count of PLC restarts (a new one resets the reader);
        ``targets`` the targets it tracks by id. An outcome of an id not tracked is dropped
        (its target already has its final fate); one of a target with a record in flight is
        kept for a later call.
        """
        if epoch != self.epoch:
            self.epoch = epoch
            self.reader.reset()
        try:
            fresh = self.reader.take(words)
        except OutcomeRingError as exc:
            self.bad_reads += 1
            logger.warning("outcome ring read ignored: %s", exc)
            fresh = []
        ready: list[tuple[T, Outcome]] = []
        seen: set[int] = set()
        waiting: dict[int, Outcome] = {}
        for o in [*self._waiting.values(), *fresh]:
            t = targets.get(o.target_id)
            if t is None or o.target_id in seen:
                self.unmatched += 1
                continue
            if o.fate is None:
                logger.warning(
                    "%s: unknown outcome code %d of target %d", OUTCOME_RING, o.code, o.target_id
                )
                continue
            if t.inflight:
                waiting[o.target_id] = o
                continue
            seen.add(o.target_id)
            ready.append((t, o))
        self._waiting = waiting
        return ready


def outcome_pc_ns(outcome: Outcome, estimate: ClockEstimate) -> int | None:
    """When the outcome happened on the PC's monotonic clock (the PLC time through the clock
    estimate), None while the estimate has no data."""
    if not estimate.used:
        return None
    return estimate.to_pc_ns(outcome.plc_us)
