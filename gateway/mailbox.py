"""The gateway's mailbox pipeline: queued targets into batches (``MbxRequest``), the sender loop
that paces the writes to the PLC's scans, the polls of ``MbxResult`` and what each record's
result code does to its target.

A room of :class:`gateway.core.Gateway` (its state is the one ``Gateway.__init__`` sets; the
rooms call each other through ``self``).
"""

from __future__ import annotations

import asyncio
import collections
import logging
from dataclasses import dataclass

from clocksync.estimator import ClockEstimate
from gateway import messages as m
from gateway.targets import Tracked
from plc.interface import (
    MBX_HEADER_WORDS,
    MBX_RECORD_WORDS,
    MbxOp,
    Mode,
    TargetResult,
)
from plclink.link import LinkError
from plclink.pc_clock import now_ns, now_s
from plclink.plcmap import (
    RegisterView,
    int_to_words,
)

logger = logging.getLogger(__name__)

LINT_MIN, LINT_MAX = -(2**63), 2**63 - 1
"""A record's fire time is a LINT of microseconds on the PLC clock."""
FC23_MAX_WRITE_WORDS = 121
"""Modbus limit of the write half of FC23 (read/write multiple registers): 11 records."""
RESULT_FATE = {
    TargetResult.ACCEPTED: m.Fate.ACCEPTED,
    TargetResult.UPDATED: m.Fate.UPDATED,
    TargetResult.CANCELLED: m.Fate.CANCELLED,
    TargetResult.DUPLICATE: m.Fate.DUPLICATE,
    TargetResult.LATE: m.Fate.LATE,
    TargetResult.FULL: m.Fate.FULL,
    TargetResult.INVALID: m.Fate.INVALID,
    TargetResult.BUSY: m.Fate.BUSY,
    TargetResult.NOT_AUTO: m.Fate.NOT_AUTO,
}
"""The fate of each mailbox result code (``plc.interface.TargetResult``, from the ST)."""


@dataclass
class BatchEntry:
    """One record of a batch and the message version it was built from."""

    t: Tracked
    msg: m.TargetMessage
    rx_ns: int
    fire_us: int
    rec: list[int]
    epoch: int = 0  # the gateway's epoch (PLC life) it was built for
    retried: bool = False  # an earlier write of this record may have been applied
    resent: bool = False  # its first batch was overwritten or lost: sent again unchanged


@dataclass
class _Batch:
    """One mailbox batch: its sequence number, words and records, the PLC life it is for."""

    seq: int
    words: list[int]
    entries: list[BatchEntry]
    epoch: int
    attempts: int = 1
    t_written: float = 0.0  # monotonic s of its last answered write


class MailboxRoom:
    """The gateway's mailbox pipeline."""

    # ------------------------------------------------------------------ sender
    def _next_seq(self) -> int:
        self._mbx_seq = self._mbx_seq % 65535 + 1
        return self._mbx_seq

    def _build_batch(self, est: ClockEstimate, cancels_only: bool = False) -> list[BatchEntry]:
        g = self.config.gateway
        limit = min(g.batch_max, self._max_records)
        now = now_ns()
        margin = int(g.fire_margin_ms * 1e6)
        batch: list[BatchEntry] = []
        # records of a batch that never reached the PLC's list (overwritten before a scan
        # applied it) or may have (its answer was lost behind a later batch): the same records
        # again, first
        while self._resend and len(batch) < limit:
            e = self._resend.popleft()
            if cancels_only and e.rec[0] != MbxOp.CANCEL:
                self._resend.appendleft(e)
                break
            batch.append(e)
        skipped: list[int] = []
        while self.queue and len(batch) < limit:
            tid = self.queue.popleft()
            t = self.targets.get(tid)
            if t is None or not t.queued:
                continue
            if t.inflight or cancels_only and t.msg.action != m.Action.CANCEL:
                skipped.append(tid)  # its batch is unresolved: the next version waits for it
                continue
            t.queued = False
            msg = t.msg
            if msg.action == m.Action.CANCEL:
                if not t.in_plc:
                    self._finish(t, m.Fate.CANCELLED, detail="cancelled before it was sent")
                    continue
                op = MbxOp.CANCEL
            else:
                op = MbxOp.UPDATE if t.in_plc else MbxOp.ADD
                if msg.t_fire_ns < now + margin:
                    self.counters.expired += 1
                    self._not_sent(t, m.Fate.EXPIRED, "update came too late",
                                   "fire time passed before sending")  # fmt: skip
                    continue
            if op == MbxOp.CANCEL:
                fire_us = t.plc_fire_us
            else:
                conv = self._plc_fire_us(est, msg)
                if conv is None:
                    self._not_sent(t, m.Fate.INVALID, "fire time not convertible",
                                   "fire time not convertible")  # fmt: skip
                    continue
                fire_us = conv
            rec = [
                op,
                t.plc_list if op == MbxOp.CANCEL else m.LIST_INDEX[msg.list],
                *int_to_words(msg.id, 2),
                *int_to_words(fire_us, 4),
                msg.lane,
                msg.duration_ms,
            ]
            t.inflight = True
            if self.journal is not None:
                self.journal.sent(tid)
            batch.append(BatchEntry(t, msg, t.t_rx_ns, fire_us, rec, self.epoch))
        self.queue.extendleft(reversed(skipped))
        return batch

    def _plc_fire_us(self, est: ClockEstimate, msg: m.TargetMessage) -> int | None:
        """``msg``'s fire time on the PLC clock, or None (counted, logged) when it cannot be
        converted into a LINT of microseconds: one target is refused, the batch goes on."""
        try:
            fire_us = est.to_plc_us(msg.t_fire_ns)
            if LINT_MIN <= fire_us <= LINT_MAX:
                return fire_us
            why = f"PLC time {fire_us} us outside a LINT"
        except (ArithmeticError, ValueError) as exc:  # OverflowError; NaN of a broken estimate
            why = f"{type(exc).__name__}: {exc}"
        self.counters.rejected += 1
        logger.error(
            "target %d: fire time %d ns not convertible to the PLC clock (%s; offset %r us, "
            "drift %r ppm)",
            msg.id,
            msg.t_fire_ns,
            why,
            est.offset_us,
            est.drift_ppm,
        )
        return None

    # The mailbox pipeline. A batch is *written* (its write answered) and stays ``_pending``
    # until a read of MbxResult shows its sequence number. With FC23 the next batch's write
    # carries that read: the PLC performs the write before the read, between the same two scans,
    # so the read shows the PLC's state before the new batch, and:
    #   MbxResult seq == pending's: the pending batch was applied; its codes are in the read;
    #   MbxResult seq == the new batch's (only for a re-written batch): the new one was applied
    #     by an earlier attempt, and the pending one may or may not have been before it;
    #   anything else: the pending batch was overwritten before a scan applied it (a sequence
    #     number skipped): its records never reached the lists.
    # Records of a batch that was overwritten, or whose answer is lost for good, are sent again
    # unchanged (same ids, same fire times) in a later batch; the PLC answers DUPLICATE for an id
    # it holds, read as "the earlier write got in". A write without an answer is written again
    # unchanged (same sequence number: FB_Mailbox applies a sequence number once).
    async def _sender_loop(self) -> None:
        while True:
            if not self.queue and not self._resend and self._busy_batch() is None:
                await self._wake_sender.wait()
            self._wake_sender.clear()
            await self.ready.wait()
            self._drop_stale_batches()
            try:
                if self._unanswered is not None:
                    w = self._unanswered
                    w.attempts += 1
                    self.counters.batch_retries += 1
                    await self._write_batch(w)
                    continue
                now = now_s()
                # the pending batch is consumed once a scan has started after its write: a
                # write before that would overwrite it (the PLC reads its mailbox once a scan)
                p = self._pending
                t_safe = p.t_written + self._spacing_s if p is not None else now
                may_write = p is None or (
                    self._pipeline and (not self._pace_writes or now >= t_safe)
                )
                batch: list[BatchEntry] = []
                if (self.queue or self._resend) and may_write:
                    est = self.clock.estimate()
                    if not est.valid or self.plc_mode != Mode.AUTO:
                        # nothing would be accepted: targets wait (CANCELs need no clock, no AUTO)
                        self._expire_waiting(
                            "no valid clock sync" if not est.valid else "PLC not in AUTO"
                        )
                        if self._resend:
                            # records sent again are retries: the PLC answers them (NOT_AUTO
                            # outside AUTO), as it answers a batch written again
                            limit = min(self.config.gateway.batch_max, self._max_records)
                            while self._resend and len(batch) < limit:
                                batch.append(self._resend.popleft())
                        elif est.valid and self._cancel_hint:
                            batch = self._build_batch(est, cancels_only=True)
                            if not batch:
                                self._cancel_hint = False
                    else:
                        batch = self._build_batch(est)
                if batch and self._pending is not None and all(e.resent for e in batch):
                    # only records to send again: overwriting the pending batch with them would
                    # gain nothing (a stalled scan would make them chase each other): poll first
                    self._resend.extendleft(reversed(batch))
                    batch = []
                if batch:
                    await self._write_batch(self._new_batch(batch))
                elif self._pending is not None:
                    # poll when the result can be there (a scan after the write), not before:
                    # every early poll costs the PLC a request
                    if self._pipeline and self._pace_writes and (self.queue or self._resend):
                        if now < t_safe:  # the next write carries the read: wait for it
                            await self._sleep_or_wake(t_safe - now)
                            continue
                    t_poll = max(
                        self._pending.t_written + self._first_poll_s,
                        self._t_polled + self._poll_every_s,
                    )
                    if now < t_poll:
                        await self._sleep_or_wake(t_poll - now)
                        continue
                    self._t_polled = now_s()
                    await self._poll_pending()
                elif self.queue or self._resend:
                    await asyncio.sleep(0.02)  # the scans above are O(queue): not too often
            except LinkError as exc:
                self._link_failed(exc)

    async def _sleep_or_wake(self, delay_s: float) -> None:
        """Wait ``delay_s`` or until new work arrives. Sub-millisecond delays are exact only on
        a loop whose selector is (``python -m gateway`` runs on ``selectors.SelectSelector``;
        epoll rounds timeouts up to whole milliseconds)."""
        # a timer that sets the wake event, rather than asyncio.wait_for (a task per wait)
        ev = self._wake_sender
        timer = asyncio.get_running_loop().call_later(delay_s, ev.set)
        try:
            await ev.wait()
        finally:
            timer.cancel()

    def _busy_batch(self) -> _Batch | None:
        return self._unanswered or self._pending

    def _new_batch(self, batch: list[BatchEntry]) -> _Batch:
        seq = self._next_seq()
        words = [seq, len(batch)]
        for e in batch:
            words.extend(e.rec)
        assert len(words) == MBX_HEADER_WORDS + MBX_RECORD_WORDS * len(batch)
        self.counters.batches += 1
        self.counters.records += len(batch)
        return _Batch(seq, words, batch, self.epoch)

    def _drop_stale_batches(self) -> None:
        """After a PLC restart the targets of unresolved batches were re-queued: forget those."""
        for b in (self._pending, self._unanswered):
            if b is not None and b.epoch != self.epoch:
                for e in b.entries:
                    e.t.inflight = False
        if self._pending is not None and self._pending.epoch != self.epoch:
            self._pending = None
        if self._unanswered is not None and self._unanswered.epoch != self.epoch:
            self._unanswered = None
        if any(e.epoch != self.epoch for e in self._resend):
            for e in self._resend:
                if e.epoch != self.epoch:
                    e.t.inflight = False
            self._resend = collections.deque(e for e in self._resend if e.epoch == self.epoch)

    async def _write_batch(self, w: _Batch) -> None:
        """Write ``w`` (FC23 with the result read, or FC16); resolve what the read shows."""
        self._unanswered = w
        addr = self.map["MbxRequest"].address
        if not self._pipeline:
            await self.link.write(addr, w.words)
            self._unanswered = None
            self._pending = w
            w.t_written = now_s()
            return
        lo, count = self._result_block
        regs = await self.link.write_read(addr, w.words, lo, count)
        t_answer = now_s()  # the batch landed before this (pacing counts from here)
        self._unanswered = None
        view = RegisterView(self.map, {lo: regs})
        if self._result_view_restart(view, w.epoch):
            return
        res = view.array("MbxResult")
        p = self._pending
        if p is not None and p is not w:
            if res[0] == p.seq and res[1] == len(p.entries):
                self._pending = None
                self._resolve(p, res[2 : 2 + len(p.entries)])
            else:
                # overwritten before a scan applied it, or (res == w: w's earlier attempt was
                # applied) perhaps applied before w: its records go again, unchanged
                maybe = res[0] in (w.seq, p.seq)
                self.counters.batches_overwritten += 1
                self._pending = None
                self._requeue_records(p, maybe_applied=maybe)
        if res[0] == w.seq and res[1] == len(w.entries):
            self._pending = None  # an earlier attempt of w was applied
            self._resolve(w, res[2 : 2 + len(w.entries)])
        else:
            self._pending = w
            w.t_written = t_answer

    async def _poll_pending(self) -> None:
        """Read MbxResult until the pending batch's sequence shows; write it again on timeout."""
        p = self._pending
        assert p is not None
        view = await self._read(["MbxResult", "SessionEcho", "Mode"])
        if self._result_view_restart(view, p.epoch):
            return
        res = view.array("MbxResult")
        if res[0] == p.seq and res[1] == len(p.entries):
            self._pending = None
            self._resolve(p, res[2 : 2 + len(p.entries)])
            return
        if now_s() - p.t_written > self.config.gateway.result_timeout_ms / 1000.0:
            logger.warning(
                "batch %d: no result within %.0f ms; retrying",
                p.seq,
                self.config.gateway.result_timeout_ms,
            )
            self._pending = None
            self._unanswered = p  # written again unchanged, same sequence number

    def _result_view_restart(self, view: RegisterView, epoch: int) -> bool:
        """Mode and the session check of a result read; True when the PLC restarted."""
        self.plc_mode = view.get("Mode")
        if (
            self._session_check(view.get("SessionEcho"), "while polling a batch")
            or epoch != self.epoch
        ):
            self._drop_stale_batches()
            return True
        return False

    def _requeue_records(self, b: _Batch, maybe_applied: bool) -> None:
        for e in reversed(b.entries):
            e.retried = e.retried or maybe_applied
            e.resent = True
            self._resend.appendleft(e)
        self._wake_sender.set()

    def _resolve(self, b: _Batch, codes: list[int]) -> None:
        for e, code in zip(b.entries, codes, strict=True):
            self._apply_result(e, code, b.attempts)

    def _expire_waiting(self, why: str) -> None:
        now = now_ns()
        margin = int(self.config.gateway.fire_margin_ms * 1e6)
        for tid in list(self.queue):
            t = self.targets.get(tid)
            if t is not None and t.queued and not t.in_plc and t.msg.t_fire_ns < now + margin:
                t.queued = False
                self.counters.expired += 1
                self._finish(t, m.Fate.EXPIRED, detail=f"{why} before the fire time")

    def _apply_result(self, e: BatchEntry, code: int, attempt: int) -> None:
        t, op, fire_us = e.t, e.rec[0], e.fire_us
        sent = (e.msg, e.rx_ns)
        newer_queued = t.queued  # a newer version arrived while this one was in flight
        t.inflight = False
        if (
            op == MbxOp.ADD
            and t.maybe_in_plc
            and code in (TargetResult.DUPLICATE, TargetResult.INVALID)
        ):
            # the batch in flight at the restart reached the new PLC with the old clock's time:
            # correct it with an UPDATE
            t.maybe_in_plc = False
            t.in_plc = True
            t.plc_fire_us = fire_us
            t.plc_list = m.LIST_INDEX[e.msg.list]
            if not t.queued:
                t.queued = True
                self.queue.appendleft(t.msg.id)
            return
        if op == MbxOp.ADD:
            t.maybe_in_plc = False
        again = attempt > 1 or e.retried
        if code == TargetResult.DUPLICATE and (
            again or op == MbxOp.ADD and t.plc_fire_us == fire_us
        ):
            # the earlier, unanswered attempt got in: the PLC holds exactly this record
            code = int(
                {
                    MbxOp.ADD: TargetResult.ACCEPTED,
                    MbxOp.UPDATE: TargetResult.UPDATED,
                    MbxOp.CANCEL: TargetResult.CANCELLED,
                }[op]
            )
        fate = RESULT_FATE.get(code, m.Fate.INVALID)
        detail = "" if code in RESULT_FATE else f"unknown PLC result code {code}"
        if (
            code in (TargetResult.ACCEPTED, TargetResult.UPDATED)
            or code == TargetResult.DUPLICATE
            and op == MbxOp.ADD
        ):
            # in the PLC's list (for DUPLICATE: it has or had this id: never an ADD again)
            t.in_plc = True
            t.plc_fire_us = fire_us
            t.plc_list = m.LIST_INDEX[e.msg.list]
            t.done = not newer_queued
            self._fate(
                t,
                fate,
                True,
                code,
                "PLC already has this id" if code == TargetResult.DUPLICATE else "",
                sent,
            )
            return
        if code == TargetResult.CANCELLED or code == TargetResult.DUPLICATE and op == MbxOp.CANCEL:
            # DUPLICATE here (first attempt): the PLC had already fired, missed or cancelled it
            t.in_plc = False
            t.queued = False
            dup = code == TargetResult.DUPLICATE
            self._fate(
                t, fate, True, code, "already fired, missed or cancelled" if dup else "", sent
            )
            t.done = True
            self._forget(t)
            return
        # LATE, FULL, INVALID, BUSY, NOT_AUTO (or DUPLICATE of an UPDATE): an ADD left nothing in
        # the PLC, an UPDATE left the previous version there
        self._fate(t, fate, True, code, detail, sent)
        if newer_queued and t.msg.action == m.Action.CANCEL and not t.in_plc:
            t.queued = False
            self._fate(t, m.Fate.CANCELLED, True, 0, "nothing to cancel: the ADD was refused")
            newer_queued = False
        t.done = not newer_queued
        if t.done and not t.in_plc:
            self._forget(t)
