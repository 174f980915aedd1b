"""The gateway's PLC session: the connection loop (backoff, ``ready``), the session id written to
``GatewaySession`` and checked in ``SessionEcho`` (0: the PLC restarted), what a restart or a
clock step does to the targets, and the clock-sync loop.

A room of :class:`gateway.core.Gateway` (its state is the one ``Gateway.__init__`` sets; the
rooms call each other through ``self``).
"""

from __future__ import annotations

import asyncio
import logging

from clocksync.estimator import ClockEstimate
from gateway import messages as m
from gateway.targets import Tracked
from plclink.link import LinkError
from plclink.pc_clock import now_ns

logger = logging.getLogger(__name__)


class SessionRoom:
    """The gateway's PLC session."""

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
