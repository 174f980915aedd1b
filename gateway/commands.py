"""The gateway's commands: the queryable ``weeder/<unit>/cmd/**`` (status, acknowledge, mode, lead
times, manual checks) and the ``CommandWord`` pulses and ``ManualRequest`` writes behind them.

A room of :class:`gateway.core.Gateway` (its state is the one ``Gateway.__init__`` sets; the
rooms call each other through ``self``).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import json
import logging
from typing import Any

import zenoh

from gateway import messages as m
from gateway.targets import _clip
from plc.interface import (
    CommandBit,
    ManualKind,
)
from plclink.link import LinkError
from plclink.pc_clock import now_s

logger = logging.getLogger(__name__)

MANUAL_KIND = {
    "pulse_cylinder": ManualKind.CYLINDER,
    "pulse_nozzle": ManualKind.NOZZLE,
    "run_rank": ManualKind.RANK,
}


class CommandRoom:
    """The gateway's commands."""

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
            await self._pulse_command(CommandBit.ACK_FAULT)
            return {"ok": True}
        if name == "mode":
            assert isinstance(body, m.ModeCommand)
            await self._pulse_command(CommandBit.AUTO if body.mode == "auto" else CommandBit.MANUAL)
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
