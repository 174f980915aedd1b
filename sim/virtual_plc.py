"""The soft PLC on virtual time: the real ST application scanned by a task of the event loop.

:class:`VirtualSoftPlc` loads the PLC program with ``plc.runtime.load(..., clock="virtual")`` and
:meth:`VirtualSoftPlc.run` scans it once every base interval (1 ms for ``plc/st_src``) exactly on
the running loop's clock (a :class:`sim.virtual_loop.VirtualTimeLoop`). The runtime's own virtual
clock then equals the loop's time since the first scan, so the PLC clock (``SOFTPLC_CLOCK_US``) is
``offset + (1 + drift) * (t - t_first_scan)``: offset and drifting against the PC clock, as on a
machine, and the gateway's clock synchronisation has real work to do.

Modbus: :attr:`VirtualSoftPlc.handler` is the soft PLC's own Modbus application layer
(``plc.runtime.modbus_pdu.PduHandler``, the one its TCP and RTU servers frame), reached through
``plclink.link.PlcLink`` with :meth:`VirtualSoftPlc.target` (the in-process transport and its
round-trip latency). A request is served at the instant it arrives, between two scans, as the
soft PLC serves it under its I/O lock.

What differs from the live soft PLC: a scan takes no virtual time (so the PLC's ``ScanTimeUs``
reads 0, as it does on OpenPLC), and the runtime's watchdog, which measures a scan's wall time,
is set to :data:`VIRTUAL_WATCHDOG_US` so that a slow or loaded host cannot fault a run whose
result must not depend on the host.

Outputs: :attr:`VirtualSoftPlc.transitions` is the coil trace
(``plc.runtime.coil_trace.CoilTrace``: every change of a %QX output), stamped with the loop's
clock (``t_mono_ns``, the virtual PC clock) and the PLC clock (``t_plc_us``).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from plc.runtime import load
from plc.runtime.coil_trace import CoilTrace
from plc.runtime.modbus_pdu import PduHandler
from plc.runtime.st_testing import declaration_natives
from plclink.link import ModbusTarget
from plclink.pc_clock import now_ns

log = logging.getLogger(__name__)

__all__ = ["VIRTUAL_WATCHDOG_US", "VirtualSoftPlc"]

VIRTUAL_WATCHDOG_US = 60_000_000
"""The runtime's scan watchdog on virtual time, us of wall time: catches an ST program that
never ends, not a loaded host (the live soft PLC's limit is 1 s)."""


class VirtualSoftPlc:
    """The soft PLC and its Modbus application layer on the event loop's clock.

    Parameters
    ----------
    sources : sequence of paths
        The ST files or folders (the application and the soft PLC's platform adapter).
    clock_offset_us : int
        PLC clock at its first scan, us. Defaults to 0.
    clock_drift_ppm : float
        PLC clock rate error, ppm. Defaults to 0.
    forces : mapping of name to value
        Variables forced before the first scan (the inputs a machine would wire). Defaults to
        none.
    """

    def __init__(
        self,
        sources: Sequence[str | Path],
        clock_offset_us: int = 0,
        clock_drift_ppm: float = 0.0,
        forces: Mapping[str, bool | int] | None = None,
    ) -> None:
        self.rt = load(
            [Path(p) for p in sources],
            clock="virtual",
            clock_offset_us=int(clock_offset_us),
            clock_drift_ppm=float(clock_drift_ppm),
            natives=declaration_natives(),
            watchdog_us=VIRTUAL_WATCHDOG_US,
        )
        for name, value in (forces or {}).items():
            self.rt.force(name, value)
        self.handler = PduHandler(self.rt)
        self.transitions: list[dict[str, Any]] = []
        self.trace = CoilTrace(self.rt, self.transitions.append, clock=now_ns)
        self.rt.after_scan.append(self.trace)
        self.interval_ns = int(self.rt.base_interval_us) * 1000
        self.t_first_scan_ns: int | None = None
        self.scans = 0

    def target(self, latency_s: float = 150e-6, device_id: int = 1) -> ModbusTarget:
        """The Modbus target of this PLC for ``plclink.link.PlcLink``: in process, ``latency_s``
        round trip (half each way), s."""
        return ModbusTarget(
            kind="inproc", handler=self.handler, latency_s=latency_s, device_id=device_id
        )

    async def run(self) -> None:
        """Scan every base interval on the loop's clock, from now until cancelled.

        Raises RuntimeError when the runtime leaves RUN (a FAULT of the ST program: the live
        soft PLC would idle and keep answering Modbus; a virtual run stops with the fault)."""
        t0 = now_ns()
        self.t_first_scan_ns = t0
        log.info(
            "soft PLC on virtual time: a scan every %d us from %.6f s",
            self.interval_ns // 1000,
            t0 / 1e9,
        )
        k = 0
        while True:
            if self.rt.state != "RUN":
                raise RuntimeError(f"soft PLC in {self.rt.state}: {self.rt.fault}")
            if self.rt.time_us * 1000 != now_ns() - t0:
                raise RuntimeError(
                    f"soft PLC time {self.rt.time_us} us is not the loop's "
                    f"{(now_ns() - t0) / 1000:.3f} us since the first scan"
                )
            self.rt.scan()
            self.scans += 1
            k += 1
            # the next scan exactly k intervals after the first (the loop moves by whole ns)
            await asyncio.sleep((t0 + k * self.interval_ns - now_ns()) / 1e9)

    @property
    def state(self) -> str:
        return str(self.rt.state)
