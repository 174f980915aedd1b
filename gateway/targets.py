"""The gateway's target book: every target id it knows (``Tracked``), messages taken in from Zenoh
and validated, the fates reported for them, the journal taken back at start and the
housekeeping that forgets targets whose time is past.

A room of :class:`gateway.core.Gateway` (its state is the one ``Gateway.__init__`` sets; the
rooms call each other through ``self``).
"""

from __future__ import annotations

import asyncio
import logging
from dataclasses import dataclass

from gateway import messages as m
from plclink.pc_clock import now_ns

logger = logging.getLogger(__name__)

DETAIL_MAX = 300
"""Longest reason the gateway puts into a fate's ``detail`` from an exception or a validation."""
RESTORED_UNKNOWN = (
    "outcome not known: its fire time passed while no gateway ran and the PLC's outcome ring "
    "no longer held it (fired, missed or cleared); it never fires again"
)
"""Detail of the final fate (``cleared``, plc_code 0) of a target taken back from the journal
whose outcome the PLC's ring had overwritten."""
OUTCOME_LOST = (
    "outcome not known: no outcome of it was read by forget_after_s past its fire time (lost in "
    "the PLC's outcome ring's overflow, e.g. while the link was down); fired or not, it never "
    "fires again"
)
"""Detail of the final fate (``cleared``, plc_code 0) of a target the PLC held whose outcome the
gateway never read (before: forgotten without a fate)."""


@dataclass
class Tracked:
    """What the gateway knows of one target id."""

    msg: m.TargetMessage
    t_rx_ns: int
    in_plc: bool = False  # the PLC's list holds it (next change is an UPDATE / CANCEL)
    queued: bool = False
    inflight: bool = False
    plc_fire_us: int = 0
    plc_list: int = 0  # the list the PLC holds it in (a CANCEL goes there)
    done: bool = False  # final fate reported and nothing pending
    maybe_in_plc: bool = False  # in flight at a PLC restart: an ADD may find it there
    restored: bool = False  # taken back from the journal after its fire time (see _housekeeping)


class TargetRoom:
    """The gateway's target book."""

    def _restore_journal(self) -> None:
        """Take back the targets an earlier gateway of this unit left unfinished (its journal,
        gateway/journal.py): those ahead are sent again (an ADD that may find them in the PLC),
        those past are waited for in the PLC's outcome ring if a record of them reached the
        PLC, else reported ``expired``."""
        assert self.journal is not None
        st = self.journal.load()
        self.journal.open(st)
        now = now_ns()
        margin = int(self.config.gateway.fire_margin_ms * 1e6)
        self.finished.update(st.finished)
        again = expired = waiting = 0
        for tid, (msg, sent) in st.live.items():
            t = Tracked(msg, now)
            self.targets[tid] = t
            if msg.action == m.Action.CANCEL or msg.t_fire_ns <= now + margin:
                if sent:  # the PLC may hold it: a CANCEL goes there, an outcome may come
                    t.in_plc = True
                    t.restored = msg.action != m.Action.CANCEL
                    t.plc_list = m.LIST_INDEX[msg.list]
                    t.done = msg.action != m.Action.CANCEL
                    if msg.action == m.Action.CANCEL:
                        t.queued = True
                        self.queue.append(tid)
                    waiting += 1
                elif msg.action == m.Action.CANCEL:
                    self._finish(t, m.Fate.CANCELLED, detail="cancelled before it was sent")
                else:
                    expired += 1
                    self.counters.expired += 1
                    self._finish(t, m.Fate.EXPIRED, detail="fire time passed while no gateway ran")
                continue
            t.maybe_in_plc = sent
            t.queued = True
            self.queue.append(tid)
            again += 1
            if sent:
                self.counters.resent += 1
                self._fate(t, m.Fate.RESENT, final=False, detail="gateway restarted: sent again")
        logger.info(
            "journal %s: %d lines (%d unreadable), %d targets taken back: %d sent again, %d "
            "waited for in the PLC, %d expired; %d finished ids",
            self.journal.path, st.lines, st.bad_lines, len(st.live), again, waiting, expired,
            len(st.finished),
        )  # fmt: skip

    # ------------------------------------------------------------------ Zenoh input
    def _on_payload(self, payload: bytes) -> None:
        """One payload of the targets key (on the loop). Never raises: an invalid message is
        rejected (counted, logged, fate ``invalid`` when it has a readable id); an exception
        while handling a valid one is a bug, logged with its traceback and counted."""
        self.counters.received += 1
        try:
            self._take_payload(payload)
        except Exception:
            self.counters.handler_errors += 1
            logger.exception("target message of %d bytes not handled", len(payload))

    def _take_payload(self, payload: bytes) -> None:
        try:
            msg = m.decode_target(payload)
        except m.MessageError as exc:
            self._reject(payload, str(exc))
            return
        if msg.unit != self.unit:
            self._reject(payload, f"unit {msg.unit!r} is not {self.unit!r}")
            return
        if msg.lane >= self.config.gateway.lanes:
            self.counters.rejected += 1
            logger.warning(
                "rejected target %d: lane %d >= %d", msg.id, msg.lane, self.config.gateway.lanes
            )
            self._fate(Tracked(msg, now_ns()), m.Fate.INVALID, detail="lane out of range")
            return
        self.accept(msg)

    def _reject(self, payload: bytes, reason: str) -> None:
        """Count and log a message that failed validation; fate ``invalid`` (final) for its id
        when one can be read (``seq`` -1 when the seq cannot). Nothing of it is kept."""
        self.counters.rejected += 1
        ident = m.readable_id(payload)
        logger.warning(
            "rejected target message%s: %s",
            f" (id {ident[0]}, seq {ident[1]})" if ident else "",
            _clip(reason),
        )
        if ident is None:
            return
        tid, seq = ident
        now = now_ns()
        fm = m.FateMessage(
            unit=self.unit,
            id=tid,
            seq=seq,
            fate=m.Fate.INVALID,
            final=True,
            t_ns=now,
            detail=_clip(f"rejected by the gateway: {reason}"),
        )
        self.counters.fates[fm.fate.value] = self.counters.fates.get(fm.fate.value, 0) + 1
        self._pub_fates.put(m.encode(fm))
        if self.on_fate is not None:
            self.on_fate(fm)

    def accept(self, msg: m.TargetMessage) -> None:
        """Take one validated target message (also the entry point for in-process publishers)."""
        now = now_ns()
        t = self.targets.get(msg.id)
        if t is None and msg.id in self.finished:
            t = Tracked(msg, now, done=True)
            seq = self.finished[msg.id]
            if msg.seq <= seq:
                self.counters.stale_msgs += 1
                self._fate(
                    t,
                    m.Fate.STALE if msg.seq < seq else m.Fate.DUPLICATE,
                    final=False,
                    detail="target already finished",
                )
            else:
                self.counters.duplicate_msgs += 1
                self._fate(t, m.Fate.DUPLICATE, final=False, detail="id already used and finished")
            return
        if t is not None:
            if msg.seq == t.msg.seq:
                self.counters.duplicate_msgs += 1
                self._fate(
                    Tracked(msg, now), m.Fate.DUPLICATE, final=False, detail="same message again"
                )
                return
            if msg.seq < t.msg.seq:
                self.counters.stale_msgs += 1
                self._fate(
                    Tracked(msg, now),
                    m.Fate.STALE,
                    final=False,
                    detail=f"seq {msg.seq} < {t.msg.seq}",
                )
                return
            if t.done and not t.in_plc:
                self.counters.duplicate_msgs += 1
                self._fate(
                    Tracked(msg, now), m.Fate.DUPLICATE, final=False, detail="id already finished"
                )
                return
            t.msg = msg
            t.t_rx_ns = now
            if self.journal is not None:
                self.journal.message(msg)
            if msg.action == m.Action.CANCEL and not t.in_plc and not t.inflight:
                self._finish(t, m.Fate.CANCELLED, detail="cancelled before it was sent")
                return
            t.done = False
        else:
            t = Tracked(msg, now)
            if msg.action == m.Action.CANCEL:
                self.targets[msg.id] = t
                self._finish(t, m.Fate.CANCELLED, detail="cancel of an id never sent")
                return
            self.targets[msg.id] = t
            if self.journal is not None:
                self.journal.message(msg)
        if not t.queued:
            t.queued = True
            self.queue.append(msg.id)
        if msg.action == m.Action.CANCEL:
            self._cancel_hint = True  # a CANCEL may go out even while ADDs wait for AUTO
        self._wake_sender.set()

    # ------------------------------------------------------------------ fates
    def _fate(
        self,
        t: Tracked,
        fate: m.Fate,
        final: bool = True,
        code: int = 0,
        detail: str = "",
        sent: tuple[m.TargetMessage, int] | None = None,
        t_ns: int | None = None,
    ) -> None:
        """Publish a fate; ``sent`` (message, receipt ns) when it answers an older version than
        ``t.msg`` (a newer one arrived while its batch was in flight); ``t_ns`` when it happened
        (default: now)."""
        msg, rx_ns = sent if sent is not None else (t.msg, t.t_rx_ns)
        now = now_ns() if t_ns is None else t_ns
        fm = m.FateMessage(
            unit=self.unit,
            id=msg.id,
            seq=msg.seq,
            fate=fate,
            final=final,
            plc_code=code,
            t_ns=now,
            latency_us=max(0, (now - rx_ns) // 1000),
            detail=detail,
        )
        self.counters.fates[fate.value] = self.counters.fates.get(fate.value, 0) + 1
        self._pub_fates.put(m.encode(fm))
        if self.on_fate is not None:
            self.on_fate(fm)

    def _not_sent(self, t: Tracked, fate: m.Fate, detail_in_plc: str, detail_new: str) -> None:
        """A message of ``t`` that will not go to the PLC: an UPDATE leaves the PLC's previous
        version in place (final fate, the target stays known); a new target is finished."""
        if t.in_plc:  # the PLC keeps the previous version
            self._fate(t, fate, True, detail=detail_in_plc)
            t.done = True
        else:
            self._finish(t, fate, detail=detail_new)

    def _finish(self, t: Tracked, fate: m.Fate, code: int = 0, detail: str = "") -> None:
        t.done = True
        self._fate(t, fate, True, code, detail)
        if not t.in_plc:
            self._forget(t)

    def _forget(self, t: Tracked) -> None:
        self.targets.pop(t.msg.id, None)
        self.finished[t.msg.id] = t.msg.seq
        if self.journal is not None:
            self.journal.finished(t.msg.id, t.msg.seq)
        while len(self.finished) > 200_000:
            self.finished.popitem(last=False)

    # ------------------------------------------------------------------ housekeeping
    async def _housekeeping_loop(self) -> None:
        """Forget targets whose fire time is well past (the PLC fired them or counts them missed)."""
        keep_ns = int(self.config.gateway.forget_after_s * 1e9)
        while True:
            await asyncio.sleep(0.1)
            now = now_ns()
            for t in list(self.targets.values()):
                if t.in_plc and not t.queued and not t.inflight and t.msg.t_fire_ns + keep_ns < now:
                    t.in_plc = False
                    # no outcome of it was read: taken back from the journal after the ring
                    # had moved on, or lost in the ring's overflow (a link drop, a SAFE)
                    self._fate(
                        t,
                        m.Fate.CLEARED,
                        True,
                        detail=RESTORED_UNKNOWN if t.restored else OUTCOME_LOST,
                    )
                    self._forget(t)
            if self.journal is not None and self.journal.due:
                self.journal.compact(
                    {
                        tid: (t.msg, t.in_plc or t.inflight or t.maybe_in_plc)
                        for tid, t in self.targets.items()
                    },
                    dict(self.finished),
                )


def _clip(text: str, limit: int = DETAIL_MAX) -> str:
    """``text`` cut to ``limit`` characters (a reason in a log line, a fate or a reply)."""
    return text if len(text) <= limit else text[: limit - 3] + "..."
