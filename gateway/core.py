"""The gateway of one unit: Zenoh targets in, mailbox batches to the PLC, fates and status out.

Tasks (one asyncio loop; Zenoh callbacks hand their payloads over thread-safely):

- connection: connect with exponential backoff, check the PLC's ``SessionEcho`` (0 = the PLC
  restarted), write ``GatewaySession``, lead times; set ``ready``;
- sender: batches up to 12 queued targets into one FC16 of ``MbxRequest``, polls ``MbxResult``
  for the per-record codes; a batch without an answer is written again unchanged (same sequence
  number, same ids: the PLC applies a sequence number once and answers DUPLICATE for an id it has,
  so nothing enters a list twice);
- heartbeat: ``HeartbeatIn`` and ``ClockSyncValid`` every ``heartbeat_period_ms``;
- status: reads the PLC's status registers, detects restarts, publishes :class:`StatusMessage`;
- clocksync: exchanges (see clocksync/), a clock step triggers a session check;
- commands: the queryable ``weeder/<unit>/cmd/**``.

Every valid target gets at least one :class:`FateMessage`; an invalid message is counted
(``rejected``), logged with the reason and answered with fate ``invalid`` when an id can be read
from it. No input ends the gateway: an exception in the handling of one message or command (a bug)
is logged with its traceback and counted (``handler_errors``), and the next one is handled; an
exception in one of the loops above still ends :meth:`Gateway.run` (a supervisor restarts the
process, see docs/gateway.md).
"""

from __future__ import annotations

import asyncio
import collections
import concurrent.futures
import contextlib
import json
import logging
import random
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import zenoh

from clocksync.estimator import ClockEstimate
from clocksync.pc_clock import now_ns, now_s
from clocksync.sync import ClockSync
from gateway import messages as m
from gateway.config import GatewayConfig
from gateway.journal import Journal
from gateway.link import LinkError, PlcLink
from gateway.outcomes import OutcomeTracker, outcome_pc_ns
from gateway.plcmap import (
    MBX_HEADER_WORDS,
    MBX_MAX_RECORDS,
    MBX_RECORD_WORDS,
    OUTPUT_COILS,
    PLC_WRITES,
    PlcMap,
    RegisterView,
    int_to_words,
)

logger = logging.getLogger(__name__)

STATUS_READ = tuple(
    n for n in PLC_WRITES if n not in ("ClockEchoUs", "PlcClockUs", "ClockEchoReply")
)
"""What the status loop reads (the clock registers are clocksync's business)."""

LINT_MIN, LINT_MAX = -(2**63), 2**63 - 1
"""A record's fire time is a LINT of microseconds on the PLC clock."""
CLOCK_WARMUP_S = 1.0
"""A gateway that has not had a valid clock estimate yet in its life (just started, e.g. by its
supervisor after a crash) leaves the PLC's ``ClockSyncValid`` as the PLC holds it for at most this
long after its first connection, writing only the heartbeat: a 0 there would put a PLC in AUTO in
SAFE (and clear its lists) for the ~50 ms a fresh estimate takes, although the previous gateway's
verdict, and every fire time the PLC holds, are still right (the PC clock is the machine's
monotonic clock; a PLC restart or a clock step is detected as before). No target is sent before
this gateway's own estimate is valid; after its first valid estimate, or this long without one,
``ClockSyncValid`` follows the verdict as always."""
DETAIL_MAX = 300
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
"""Longest reason the gateway puts into a fate's ``detail`` from an exception or a validation."""

FC23_MAX_WRITE_WORDS = 121
"""Modbus limit of the write half of FC23 (read/write multiple registers): 11 records."""
OP_ADD, OP_UPDATE, OP_CANCEL = 1, 2, 3
R_NONE, R_ACCEPTED, R_UPDATED, R_CANCELLED, R_DUPLICATE = 0, 1, 2, 3, 4
R_LATE, R_FULL, R_INVALID, R_BUSY, R_NOT_AUTO = 5, 6, 7, 8, 9
MODE_SAFE, MODE_AUTO, MODE_MANUAL = 0, 1, 2
RESULT_FATE = {
    R_ACCEPTED: m.Fate.ACCEPTED,
    R_UPDATED: m.Fate.UPDATED,
    R_CANCELLED: m.Fate.CANCELLED,
    R_DUPLICATE: m.Fate.DUPLICATE,
    R_LATE: m.Fate.LATE,
    R_FULL: m.Fate.FULL,
    R_INVALID: m.Fate.INVALID,
    R_BUSY: m.Fate.BUSY,
    R_NOT_AUTO: m.Fate.NOT_AUTO,
}
MANUAL_KIND = {"pulse_cylinder": 1, "pulse_nozzle": 2, "run_rank": 3}
CMD_ACK_FAULT, CMD_AUTO, CMD_MANUAL = 1, 2, 4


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


@dataclass
class Counters:
    received: int = 0
    rejected: int = 0
    duplicate_msgs: int = 0
    stale_msgs: int = 0
    batches: int = 0
    batch_retries: int = 0
    batches_overwritten: int = 0
    records: int = 0
    expired: int = 0
    resent: int = 0
    plc_restarts: int = 0
    clock_steps: int = 0
    reconnects: int = 0
    link_errors: int = 0
    outcomes: int = 0  # entries read from the PLC's outcome ring
    outcomes_lost: int = 0  # outcomes overwritten in the ring before a read saw them
    handler_errors: int = 0  # exceptions caught in a message or command handler (bugs)
    fates: dict[str, int] = field(default_factory=dict)

    def as_dict(self) -> dict[str, int]:
        d = {k: v for k, v in self.__dict__.items() if isinstance(v, int)}
        d.update({f"fate_{k}": v for k, v in self.fates.items()})
        return d


class Gateway:
    """One unit's gateway. ``await gw.run()`` until cancelled (or ``gw.stop()``).

    Time is the running event loop's clock (:mod:`clocksync.pc_clock`: ``time.monotonic`` on an
    ordinary loop, simulated time on a virtual-time one). ``rng`` draws the session id, the first
    mailbox sequence number, the first manual-request id, the reconnection jitter and clock
    sync's first token; it defaults to an unseeded ``random.Random`` (a seeded one makes a
    virtual-time run reproducible).
    """

    def __init__(
        self,
        config: GatewayConfig,
        session: zenoh.Session,
        pmap: PlcMap | None = None,
        link: PlcLink | None = None,
        rng: random.Random | None = None,
    ) -> None:
        self.config = config
        self.unit = config.unit
        self.session = session
        self.map = pmap or PlcMap.from_st(config.st_paths())
        self.link = link or PlcLink(config.modbus)
        self.rng = rng if rng is not None else random.Random()
        g = config.gateway
        self.clock = ClockSync(
            self.link, self.map, config.clocksync.to_config(), self._on_clock_step, rng=self.rng
        )
        self.counters = Counters()
        self.targets: dict[int, Tracked] = {}
        self.finished: collections.OrderedDict[int, int] = collections.OrderedDict()  # id -> seq
        self.queue: collections.deque[int] = collections.deque()
        self.ready = asyncio.Event()
        self._wake_sender = asyncio.Event()
        self._wake_heartbeat = asyncio.Event()
        self._cancel_hint = False
        # the mailbox pipeline (see _sender_loop)
        self._pending: _Batch | None = None  # written, result not seen yet
        self._unanswered: _Batch | None = None  # its write got no answer: written again
        self._resend: collections.deque[BatchEntry] = collections.deque()
        blocks = self.map.read_blocks(["MbxResult", "SessionEcho", "Mode"])
        self._result_block = blocks[0]
        self._pipeline = g.pipeline and len(blocks) == 1
        self._max_records = (
            (FC23_MAX_WRITE_WORDS - MBX_HEADER_WORDS) // MBX_RECORD_WORDS
            if self._pipeline
            else MBX_MAX_RECORDS
        )
        # pacing (see _sender_loop): the PLC applies its mailbox once per scan of the task
        scan_us = g.scan_period_ms * 1000.0 if g.scan_period_ms else self.map.scan_period_us
        self.scan_period_s = (scan_us or 1000.0) / 1e6
        # A write answered at t landed before t; the PLC's scans start one period apart, so a
        # scan has started (and consumed that batch) by t + one period; the margin is for a
        # scan that starts late. Polls: the first when the result is as good as there, then
        # four a period.
        self._spacing_s = self.scan_period_s * 1.05 + 50e-6
        self._pace_writes = g.pace_writes
        self._first_poll_s = (
            self._spacing_s if g.pace_writes and self._pipeline else self.scan_period_s * 0.5
        )
        self._poll_every_s = self.scan_period_s * 0.25
        self._t_polled = 0.0
        self._link_down = asyncio.Event()
        self.session_id = self.rng.randint(1, 65535)
        self.epoch = 0  # +1 at every detected PLC restart
        self._mbx_seq = self.rng.randint(1, 65535)
        self._heartbeat = 0
        self._manual_id = self.rng.randint(1, 65535)
        self._command_word = 0
        self._status: dict[str, Any] = {}
        self._clock_valid_written: int | None = None
        self._clock_valid_once = False  # a valid estimate seen in this gateway's life
        self._t_first_connect_ns: int | None = None
        self._connected_once = False
        self.plc_mode: int | None = None  # last Mode read (None: not known yet)
        self._session_confirmed = False
        self._session_written_ns = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._stop_event: asyncio.Event | None = None
        self._stop_requested = False
        self._lead_time_us = list(g.lead_time_us) if g.lead_time_us else None
        # the actuator timing the program has variables for, their element counts checked once
        self._actuator_timing = {
            name: list(values)
            for name, values in (config.actuator_timing_ms or {}).items()
            if name in self.map.regs
        }
        for name, values in self._actuator_timing.items():
            if len(values) != self.map[name].count:
                raise ValueError(
                    f"actuator timing {name}: {len(values)} values for the PLC's "
                    f"{self.map[name].count} elements ({self.map.source})"
                )
        # not express: an express put flushes one message per write, 50-100 us on the loop's
        # thread (a fate per target); without it Zenoh batches only under back-pressure
        self._pub_fates = session.declare_publisher(
            m.key_fates(self.unit), congestion_control=zenoh.CongestionControl.BLOCK
        )
        self._pub_status = session.declare_publisher(m.key_status(self.unit))
        self._sub: Any = None
        self._queryable: Any = None
        self.on_fate: Callable[[m.FateMessage], None] | None = None  # test / bench hook
        self.outcomes = OutcomeTracker.for_map(self.map)  # None: the program has no ring
        self.journal = Journal(g.journal) if g.journal else None  # see gateway/journal.py

    # ------------------------------------------------------------------ lifecycle
    async def run(self) -> None:
        self._loop = asyncio.get_running_loop()
        loop = self._loop
        if self.journal is not None:
            self._restore_journal()
        self._sub = self.session.declare_subscriber(
            m.key_targets(self.unit),
            lambda s: loop.call_soon_threadsafe(self._on_payload, s.payload.to_bytes()),
        )
        self._queryable = self.session.declare_queryable(m.key_cmd(self.unit), self._on_query)
        logger.info(
            "gateway of unit %s: targets on %s, PLC on %s",
            self.unit,
            m.key_targets(self.unit),
            self.link.target.describe(),
        )
        self._tasks = [
            asyncio.create_task(self._connection_loop(), name="connection"),
            asyncio.create_task(self._sender_loop(), name="sender"),
            asyncio.create_task(self._heartbeat_loop(), name="heartbeat"),
            asyncio.create_task(self._status_loop(), name="status"),
            asyncio.create_task(self._clock_loop(), name="clocksync"),
            asyncio.create_task(self._housekeeping_loop(), name="housekeeping"),
        ]
        self._stop_event = asyncio.Event()
        if self._stop_requested:
            self._stop_event.set()
        stopper = asyncio.create_task(self._stop_event.wait(), name="stop")
        try:
            done, _ = await asyncio.wait(
                [*self._tasks, stopper], return_when=asyncio.FIRST_COMPLETED
            )
            for t in done:
                if t is not stopper and not t.cancelled() and t.exception() is not None:
                    raise t.exception()  # type: ignore[misc]
        finally:
            # a cancel landing while pymodbus completes a request can be swallowed (Python 3.11
            # wait_for): cancel again until every task has really ended
            pending = [*self._tasks, stopper]
            while any(not t.done() for t in pending):
                for t in pending:
                    t.cancel()
                await asyncio.wait(pending, timeout=0.05)
            self._sub.undeclare()
            self._queryable.undeclare()
            self._pub_fates.undeclare()
            self._pub_status.undeclare()
            await self.link.close()
            if self.journal is not None:
                self.journal.close()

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

    def stop(self) -> None:
        """Make :meth:`run` return (safe from any thread, also before it started)."""
        self._stop_requested = True
        loop, event = self._loop, self._stop_event
        if loop is None or event is None:
            return
        if loop.is_running() and not loop.is_closed():
            try:
                running = asyncio.get_running_loop()
            except RuntimeError:
                running = None
            if running is loop:
                event.set()
            else:
                loop.call_soon_threadsafe(event.set)

    def _link_failed(self, exc: Exception) -> None:
        self.counters.link_errors += 1
        if self.ready.is_set():
            logger.warning("PLC link lost: %s", exc)
        self.ready.clear()
        self._link_down.set()

    async def _connection_loop(self) -> None:
        g = self.config.gateway
        backoff = g.backoff_min_ms / 1000.0
        first = True
        while True:
            if not self.ready.is_set():
                await self.link.close()
                if await self.link.connect():
                    try:
                        await self._on_connect()
                        backoff = g.backoff_min_ms / 1000.0
                        if not first:
                            self.counters.reconnects += 1
                        first = False
                        self._link_down.clear()
                        self.ready.set()
                        self._wake_sender.set()
                        continue
                    except LinkError as exc:
                        logger.warning("PLC setup after connect failed: %s", exc)
                await asyncio.sleep(backoff * self.rng.uniform(0.8, 1.2))
                backoff = min(backoff * 2, g.backoff_max_ms / 1000.0)
                continue
            await self._link_down.wait()

    async def _on_connect(self) -> None:
        view = await self._read(["SessionEcho", "MbxResult"])
        echo = view.get("SessionEcho")
        if self._connected_once:
            self._session_check(echo, "after reconnect")
        elif echo != self.session_id:
            self._session_confirmed = False
        self._connected_once = True
        if self._t_first_connect_ns is None:
            self._t_first_connect_ns = now_ns()
        if not self._session_confirmed:
            await self._write_session()
        plc_last = view.get("MbxResult", 0)
        if self._mbx_seq == plc_last:
            self._mbx_seq = self._mbx_seq % 65535 + 1
        await self._write_heartbeat()

    async def _write_session(self) -> None:
        """Write GatewaySession (and the lead times and actuator timing, also lost at a PLC
        restart)."""
        await self.link.write(self.map["GatewaySession"].address, [self.session_id])
        if self._lead_time_us is not None:
            await self._write_lead_times(self._lead_time_us)
        await self._write_actuator_timing()
        self._session_written_ns = now_ns()

    def _session_check(self, echo: int, where: str) -> bool:
        """Every read of SessionEcho comes here. True when it revealed a PLC restart."""
        if echo == self.session_id:
            self._session_confirmed = True
            return False
        if self._session_confirmed:
            self._session_confirmed = False
            self._on_plc_restart(f"SessionEcho {echo} {where}, ours {self.session_id}")
            return True
        return False

    # ------------------------------------------------------------------ restarts / clock
    def _on_plc_restart(self, reason: str) -> None:
        """The PLC lost its memory: its lists are empty. Re-queue what is still in the future."""
        self.epoch += 1
        self.counters.plc_restarts += 1
        logger.warning("PLC restart detected (%s): epoch %d", reason, self.epoch)
        self.clock.reset()
        self._clock_valid_written = None
        now = now_ns()
        margin = int(self.config.gateway.fire_margin_ms * 1e6)
        requeue = []
        gone: list[Tracked] = []
        for tid, t in self.targets.items():
            if not (t.in_plc or t.inflight or t.queued):
                continue
            if t.inflight:
                t.maybe_in_plc = True  # its batch may have landed in the new PLC life
            t.inflight = False
            was_in_plc = t.in_plc
            t.in_plc = False
            if t.msg.action == m.Action.CANCEL and not was_in_plc:
                continue
            if t.msg.t_fire_ns > now + margin and t.msg.action != m.Action.CANCEL:
                if was_in_plc:
                    self.counters.resent += 1
                    self._fate(t, m.Fate.RESENT, final=False, detail=reason)
                if not t.queued:
                    requeue.append(tid)
                    t.queued = True
                t.done = False
            elif was_in_plc:
                t.done = True  # in the past: fired (or missed) before the restart; never again
                gone.append(t)
        for t in gone:
            # its time came while the PLC held it and before an outcome of it was read: it
            # fired before the restart or was lost with the PLC's lists; it never fires now
            self._fate(
                t,
                m.Fate.CLEARED,
                True,
                detail="PLC restarted after its fire time, before its outcome was read: fired "
                "before the restart or lost with the PLC's lists (not known); never fired again",
            )
            self._forget(t)
        self.queue.extendleft(reversed(requeue))
        self._wake_sender.set()

    def _on_clock_step(self) -> None:
        self.counters.clock_steps += 1
        logger.warning("clock step: checking the PLC session")
        if self._loop is not None:
            self._loop.create_task(self._check_session_after_step())

    async def _check_session_after_step(self) -> None:
        try:
            view = await self._read(["SessionEcho"])
        except LinkError as exc:
            self._link_failed(exc)
            return
        if not self._session_check(view.get("SessionEcho"), "after a clock step"):
            # same PLC life, its clock jumped: move the pending targets to the new clock
            for tid, t in self.targets.items():
                if t.in_plc and not t.queued and t.msg.action != m.Action.CANCEL:
                    t.queued = True
                    self.queue.append(tid)
            self._wake_sender.set()

    async def _clock_loop(self) -> None:
        cfg = self.clock.config
        while True:
            await self.ready.wait()
            try:
                est = await self.clock.step_once()
                period = cfg.period_s if est.valid else cfg.fast_period_s
                if (1 if est.valid else 0) != self._clock_valid_written:
                    self._wake_heartbeat.set()  # ClockSyncValid follows the verdict at once
            except LinkError as exc:
                self._link_failed(exc)
                continue
            await asyncio.sleep(period)

    def clock_estimate(self) -> ClockEstimate:
        return self.clock.estimate()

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
            if cancels_only and e.rec[0] != OP_CANCEL:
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
                op = OP_CANCEL
            else:
                op = OP_UPDATE if t.in_plc else OP_ADD
                if msg.t_fire_ns < now + margin:
                    self.counters.expired += 1
                    self._not_sent(t, m.Fate.EXPIRED, "update came too late",
                                   "fire time passed before sending")  # fmt: skip
                    continue
            if op == OP_CANCEL:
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
                t.plc_list if op == OP_CANCEL else m.LIST_INDEX[msg.list],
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
                    if not est.valid or self.plc_mode != MODE_AUTO:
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
        if op == OP_ADD and t.maybe_in_plc and code in (R_DUPLICATE, R_INVALID):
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
        if op == OP_ADD:
            t.maybe_in_plc = False
        again = attempt > 1 or e.retried
        if code == R_DUPLICATE and (again or op == OP_ADD and t.plc_fire_us == fire_us):
            # the earlier, unanswered attempt got in: the PLC holds exactly this record
            code = {OP_ADD: R_ACCEPTED, OP_UPDATE: R_UPDATED, OP_CANCEL: R_CANCELLED}[op]
        fate = RESULT_FATE.get(code, m.Fate.INVALID)
        detail = "" if code in RESULT_FATE else f"unknown PLC result code {code}"
        if code in (R_ACCEPTED, R_UPDATED) or code == R_DUPLICATE and op == OP_ADD:
            # in the PLC's list (for DUPLICATE: it has or had this id: never an ADD again)
            t.in_plc = True
            t.plc_fire_us = fire_us
            t.plc_list = m.LIST_INDEX[e.msg.list]
            t.done = not newer_queued
            self._fate(
                t, fate, True, code, "PLC already has this id" if code == R_DUPLICATE else "", sent
            )
            return
        if code == R_CANCELLED or code == R_DUPLICATE and op == OP_CANCEL:
            # DUPLICATE here (first attempt): the PLC had already fired, missed or cancelled it
            t.in_plc = False
            t.queued = False
            dup = code == R_DUPLICATE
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

    # ------------------------------------------------------------------ heartbeat / status
    async def _write_heartbeat(self) -> None:
        if not self._session_confirmed and now_ns() - self._session_written_ns > 20_000_000:
            await self._write_session()
        self._heartbeat = self._heartbeat % 65535 + 1
        est = self.clock.estimate()
        valid = 1 if est.valid else 0
        self._clock_valid_once |= est.valid
        hb = self.map["HeartbeatIn"]
        cv = self.map["ClockSyncValid"]
        t0 = self._t_first_connect_ns
        if (
            not self._clock_valid_once
            and est.steps == 0
            and (t0 is None or now_ns() - t0 < CLOCK_WARMUP_S * 1e9)
        ):
            await self.link.write(hb.address, [self._heartbeat])  # see CLOCK_WARMUP_S
            return
        if cv.address == hb.address + 1:
            await self.link.write(hb.address, [self._heartbeat, valid])
        else:
            await self.link.write(hb.address, [self._heartbeat])
            await self.link.write(cv.address, [valid])
        if valid != self._clock_valid_written:
            logger.info("ClockSyncValid := %d (%s)", valid, self.clock.estimate().reason or "good")
            self._clock_valid_written = valid

    async def _heartbeat_loop(self) -> None:
        period = self.config.gateway.heartbeat_period_ms / 1000.0
        while True:
            await self.ready.wait()
            try:
                await self._write_heartbeat()
            except LinkError as exc:
                self._link_failed(exc)
                continue
            self._wake_heartbeat.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake_heartbeat.wait(), period)

    async def _read(self, names: list[str] | tuple[str, ...]) -> RegisterView:
        blocks = {}
        for addr, count in self.map.read_blocks(list(names)):
            blocks[addr] = await self.link.read(addr, count)
        return RegisterView(self.map, blocks)

    async def read_status(self) -> dict[str, Any]:
        view = await self._read(STATUS_READ)
        sw = view.get("StatusWord")
        lc = view.array("ListCounters")
        return {
            "status_word": sw,
            "flags": {name: bool(sw >> i & 1) for i, name in enumerate(m.STATUS_FLAGS)},
            "mode": view.get("Mode"),
            "fault_code": view.get("FaultCode"),
            "session_echo": view.get("SessionEcho"),
            "scan_time_us": view.get("ScanTimeUs"),
            "pending_count": view.array("PendingCount"),
            "list_counters": {
                lst.value: dict(zip(m.LIST_COUNTER_NAMES, lc[7 * i : 7 * i + 7], strict=True))
                for lst, i in m.LIST_INDEX.items()
            },
            "shot_count": view.array("ShotCount"),
            "manual_result": view.array("ManualResult"),
            "outputs": await self._read_outputs(),
        }

    async def _read_outputs(self) -> list[bool]:
        """The valve coils, cylinders then nozzles (one FC1 over both), if the program has them."""
        coils = self.map.coils
        if not all(name in coils for name in OUTPUT_COILS):
            return []
        spans = [coils[name] for name in OUTPUT_COILS]
        lo = min(a for a, _ in spans)
        hi = max(a + n for a, n in spans)
        bits = await self.link.read_coils(lo, hi - lo)
        return [b for a, n in spans for b in bits[a - lo : a - lo + n]]

    def status_message(self) -> m.StatusMessage:
        st = self._status
        est = self.clock.estimate()
        return m.StatusMessage(
            unit=self.unit,
            t_ns=now_ns(),
            connected=self.ready.is_set(),
            plc_restarts=self.counters.plc_restarts,
            session=self.session_id,
            status_word=st.get("status_word", 0),
            flags=st.get("flags", {}),
            mode=st.get("mode", 0),
            fault_code=st.get("fault_code", 0),
            scan_time_us=st.get("scan_time_us", 0),
            pending_count=st.get("pending_count", []),
            list_counters=st.get("list_counters", {}),
            shot_count=st.get("shot_count", []),
            outputs=st.get("outputs", []),
            clock=m.ClockState(
                valid=est.valid,
                offset_us=est.offset_us if est.used else 0.0,
                drift_ppm=est.drift_ppm,
                uncertainty_us=min(est.uncertainty_us, 1e12),
                samples=est.samples,
                steps=est.steps,
                reason=est.reason,
            ),
            gateway_counters=self.counters.as_dict(),
        )

    async def _status_loop(self) -> None:
        period = self.config.gateway.status_period_ms / 1000.0
        while True:
            await self.ready.wait()
            try:
                self._status = await self.read_status()
            except LinkError as exc:
                self._link_failed(exc)
                continue
            if not self._session_check(self._status["session_echo"], "in the status"):
                await self._poll_outcomes()  # read after Mode: a SAFE's clears are in the ring
                self._mode_seen(self._status["mode"])
            self._pub_status.put(m.encode(self.status_message()))
            await asyncio.sleep(period)

    async def _poll_outcomes(self) -> None:
        """Final fates from the PLC's outcome ring (gateway/outcomes.py): fired, missed,
        cleared, each timed when it happened on the PLC."""
        if self.outcomes is None:
            return
        try:
            words = await self.link.read(*self.outcomes.block)
        except LinkError as exc:
            self._link_failed(exc)
            return
        est = self.clock.estimate()
        for t, o in self.outcomes.take(words, self.epoch, self.targets):
            assert o.fate is not None
            t.in_plc = t.queued = False
            t.done = True
            self._fate(t, o.fate, True, o.code, o.detail, t_ns=outcome_pc_ns(o, est))
            self._forget(t)
        self.counters.outcomes = self.outcomes.reader.taken
        self.counters.outcomes_lost = self.outcomes.reader.lost

    def _mode_seen(self, mode: int) -> None:
        """In SAFE the PLC clears its lists: what the gateway thought was there will not fire."""
        self.plc_mode = mode
        if mode != MODE_SAFE:
            return
        for t in list(self.targets.values()):
            if t.in_plc and not t.inflight:
                t.in_plc = False
                t.queued = False
                self._finish(t, m.Fate.CLEARED, detail="PLC in SAFE: lists cleared")

    # ------------------------------------------------------------------ commands
    async def _write_values(self, name: str, values: list[int]) -> None:
        """Write ``values`` to the elements of variable ``name`` (each its register words)."""
        reg = self.map[name]
        words: list[int] = []
        for v in values:
            words.extend(int_to_words(int(v), reg.words))
        await self.link.write(reg.address, words)

    async def _write_lead_times(self, values: list[int]) -> None:
        await self._write_values("LeadTimeUs", values)

    async def _write_actuator_timing(self) -> None:
        """CylExtendMs, CylRetractMs, NozzleMinOffMs from the unit file, where the program has
        them (``_actuator_timing``, checked against the program at start)."""
        for name, values in self._actuator_timing.items():
            await self._write_values(name, values)
        if self._actuator_timing:
            logger.info("actuator timing written: %s", self._actuator_timing)

    async def _pulse_command(self, bit: int) -> None:
        cw = self.map["CommandWord"]
        await self.link.write(cw.address, [bit])
        await self._wait_scans(3)
        await self.link.write(cw.address, [0])

    async def _wait_scans(self, n: int) -> None:
        """Wait until the PLC has run ``n`` more scans (its clock moved on), at most 0.5 s."""
        last = (await self._read(["PlcClockUs"])).get("PlcClockUs")
        seen = 0
        deadline = now_s() + 0.5
        while seen < n and now_s() < deadline:
            await asyncio.sleep(0.0005)
            now = (await self._read(["PlcClockUs"])).get("PlcClockUs")
            if now != last:
                seen += 1
                last = now

    async def command(self, name: str, payload: bytes) -> dict[str, Any]:
        """Execute one HMI command; returns the reply object (raises ValueError on bad input)."""
        if name not in m.COMMANDS:
            raise ValueError(f"unknown command {name!r}; known: {sorted(m.COMMANDS)}")
        model = m.COMMANDS[name]
        body = m.decode(model, payload or b"{}") if model is not None else None
        if name == "status":
            return {"ok": True, "status": json.loads(self.status_message().model_dump_json())}
        if not self.ready.is_set():
            raise LinkError("PLC not connected")
        if name == "ack_fault":
            await self._pulse_command(CMD_ACK_FAULT)
            return {"ok": True}
        if name == "mode":
            assert isinstance(body, m.ModeCommand)
            await self._pulse_command(CMD_AUTO if body.mode == "auto" else CMD_MANUAL)
            view = await self._read(["Mode"])
            return {"ok": True, "mode": view.get("Mode")}
        if name == "lead_times":
            assert isinstance(body, m.LeadTimesCommand)
            self._lead_time_us = list(body.lead_time_us)
            await self._write_lead_times(self._lead_time_us)
            return {"ok": True, "lead_time_us": self._lead_time_us}
        assert isinstance(body, m.ManualCommand)
        self._manual_id = self._manual_id % 65535 + 1
        req = self.map["ManualRequest"]
        await self.link.write(
            req.address, [self._manual_id, MANUAL_KIND[body.kind], body.index, body.pulse_ms]
        )
        deadline = now_s() + 1.0
        while now_s() < deadline:
            view = await self._read(["ManualResult"])
            if view.get("ManualResult", 0) == self._manual_id:
                return {
                    "ok": True,
                    "request_id": self._manual_id,
                    "result": view.get("ManualResult", 1),
                }
            await asyncio.sleep(0.001)
        return {"ok": False, "request_id": self._manual_id, "error": "no answer from the PLC"}

    def _on_query(self, query: zenoh.Query) -> None:
        """Zenoh thread: run the command on the gateway's loop and reply (2 s at most)."""
        key = str(query.key_expr)
        name = key.rsplit("/", 1)[-1]
        loop = self._loop
        fut: concurrent.futures.Future[dict[str, Any]] | None = None
        try:
            try:
                payload = query.payload.to_bytes() if query.payload is not None else b""
                if loop is None:
                    raise LinkError("gateway not running")
                fut = asyncio.run_coroutine_threadsafe(self.command(name, payload), loop)
                reply = fut.result(timeout=2.0)
            except (ValueError, LinkError, TimeoutError) as exc:
                logger.warning("command %s failed: %s", key, _clip(str(exc)))
                reply = {"ok": False, "error": _clip(str(exc)) or type(exc).__name__}
            except Exception as exc:  # a bug: logged, counted, answered; the gateway goes on
                self.counters.handler_errors += 1
                logger.exception("command %s: unexpected error", key)
                reply = {"ok": False, "error": _clip(f"internal error: {type(exc).__name__}")}
            if fut is not None and not fut.done():
                fut.cancel()  # timed out: do not let it act later
            query.reply(key, json.dumps(reply).encode())
        except Exception:  # the reply itself failed (query gone): nothing left to answer
            self.counters.handler_errors += 1
            logger.exception("command %s: no reply sent", key)
        finally:
            query.drop()  # finalise now: the querier gets its answer without waiting for a timeout


def _clip(text: str, limit: int = DETAIL_MAX) -> str:
    """``text`` cut to ``limit`` characters (a reason in a log line, a fate or a reply)."""
    return text if len(text) <= limit else text[: limit - 3] + "..."
