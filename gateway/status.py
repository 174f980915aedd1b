"""The gateway's heartbeat and status: ``HeartbeatIn`` and ``ClockSyncValid`` written, the PLC's
status registers, outputs and outcome ring read, the status message published, and the writes
of lead times and actuator timing.

A room of :class:`gateway.core.Gateway` (its state is the one ``Gateway.__init__`` sets; the
rooms call each other through ``self``).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from typing import Any

from gateway import messages as m
from gateway.outcomes import outcome_pc_ns
from plc.interface import (
    Mode,
)
from plclink.link import LinkError
from plclink.pc_clock import now_ns
from plclink.plcmap import (
    OUTPUT_COILS,
    PLC_WRITES,
    RegisterView,
    int_to_words,
)

logger = logging.getLogger(__name__)

STATUS_READ = tuple(
    n for n in PLC_WRITES if n not in ("ClockEchoUs", "PlcClockUs", "ClockEchoReply")
)
"""What the status loop reads (the clock registers are clocksync's business)."""
CLOCK_WARMUP_S = 1.0
"""A gateway that has not had a valid clock estimate yet in its life (just started, e.g. by its
supervisor after a crash) leaves the PLC's ``ClockSyncValid`` as the PLC holds it for at most this
long after its first connection, writing only the heartbeat: a 0 there would put a PLC in AUTO in
SAFE (and clear its lists) for the ~50 ms a fresh estimate takes, although the previous gateway's
verdict, and every fire time the PLC holds, are still right (the PC clock is the machine's
monotonic clock; a PLC restart or a clock step is detected as before). No target is sent before
this gateway's own estimate is valid; after its first valid estimate, or this long without one,
``ClockSyncValid`` follows the verdict as always."""


class StatusRoom:
    """The gateway's heartbeat and status."""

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
        n = len(m.LIST_COUNTER_NAMES)  # per list (CountersPerList)
        return {
            "status_word": sw,
            "flags": {name: bool(sw >> i & 1) for i, name in enumerate(m.STATUS_FLAGS)},
            "mode": view.get("Mode"),
            "fault_code": view.get("FaultCode"),
            "session_echo": view.get("SessionEcho"),
            "scan_time_us": view.get("ScanTimeUs"),
            "pending_count": view.array("PendingCount"),
            "list_counters": {
                lst.value: dict(zip(m.LIST_COUNTER_NAMES, lc[n * i : n * (i + 1)], strict=True))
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
        if mode != Mode.SAFE:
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
