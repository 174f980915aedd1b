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

:class:`Gateway` holds the state and the lifecycle (``run``, ``stop``); its methods live in rooms
of their own, one module each: :mod:`gateway.session` (connection, session, restarts, clock
sync), :mod:`gateway.targets` (the target book, fates, journal, housekeeping),
:mod:`gateway.mailbox` (batches, the sender, results), :mod:`gateway.status` (heartbeat, status,
outcomes) and :mod:`gateway.commands` (the command queryable).
"""

from __future__ import annotations

import asyncio
import collections
import logging
import random
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import zenoh

from clocksync.sync import ClockSync
from gateway import messages as m
from gateway.commands import CommandRoom
from gateway.config import GatewayConfig
from gateway.journal import Journal
from gateway.mailbox import FC23_MAX_WRITE_WORDS, BatchEntry, MailboxRoom, _Batch
from gateway.outcomes import OutcomeTracker
from gateway.session import SessionRoom
from gateway.status import StatusRoom
from gateway.targets import TargetRoom, Tracked
from plc.interface import (
    MBX_HEADER_WORDS,
    MBX_MAX_RECORDS,
    MBX_RECORD_WORDS,
)
from plclink.link import PlcLink
from plclink.plcmap import (
    PlcMap,
)

logger = logging.getLogger(__name__)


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


class Gateway(SessionRoom, TargetRoom, MailboxRoom, StatusRoom, CommandRoom):
    """One unit's gateway. ``await gw.run()`` until cancelled (or ``gw.stop()``).

    Time is the running event loop's clock (:mod:`plclink.pc_clock`: ``time.monotonic`` on an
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
