"""Drive the PLC application on the soft PLC the way the gateway and the machine do.

Registers are written and read through the runtime's process image with OpenPLC's Modbus map
(the same code the soft PLC's Modbus server uses, minus the socket), at the addresses the located
variables declare (``rt.located`` -> :func:`plc.regmap.register_of`): nothing here knows an
address. Physical inputs are set in the image's %IX bits, outputs read from its %QX bits, so the
process-image latching of the runtime is part of every test.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from plc.interface import (
    LIST_COUNTERS,
    CommandBit,
    Fault,
    ListIndex,
    ManualResult,
    MbxOp,
    Mode,
    TargetOutcome,
    TargetResult,
)
from plc.regmap import Register, registers_of
from plc.runtime import load
from plc.sources import softplc_program

logger = logging.getLogger(__name__)

SOFTPLC_SOURCES = softplc_program()

# The interface's codes and bits, as the ST declares them (plc.interface, generated from it).
OP_ADD, OP_UPDATE, OP_CANCEL = MbxOp
FRONT, REAR, SPRAY = ListIndex
NONE, ACCEPTED, UPDATED, CANCELLED, DUPLICATE, LATE, FULL, INVALID, BUSY, NOT_AUTO = TargetResult
F_NONE, F_ESTOP, F_DISABLED, F_HEARTBEAT, F_CLOCK_SYNC, F_MAX_ON, F_SENSOR = Fault
MR_NONE, MR_RUNNING, MR_DONE, MR_MODE, MR_MOVING, MR_PENDING, MR_INVALID, MR_BUSY, MR_ABORTED = (
    ManualResult
)
MODE_SAFE, MODE_AUTO, MODE_MANUAL = Mode
OC_NONE, OC_FIRED, OC_MISSED, OC_CLEARED = TargetOutcome
CMD_ACK, CMD_AUTO, CMD_MANUAL, CMD_SAFE = CommandBit
COUNTERS = LIST_COUNTERS
SIGNED = {"SINT", "INT", "DINT", "LINT"}


@dataclass(frozen=True)
class Record:
    """One mailbox record (docs/plc-interface.md, "Target record")."""

    op: int
    list_index: int
    target_id: int
    fire_us: int = 0
    lane: int = 0
    duration_ms: int = 0

    def words(self) -> list[int]:
        fire = self.fire_us & 0xFFFF_FFFF_FFFF_FFFF
        return [
            self.op,
            self.list_index,
            (self.target_id >> 16) & 0xFFFF,
            self.target_id & 0xFFFF,
            (fire >> 48) & 0xFFFF,
            (fire >> 32) & 0xFFFF,
            (fire >> 16) & 0xFFFF,
            fire & 0xFFFF,
            self.lane & 0xFFFF,
            self.duration_ms & 0xFFFF,
        ]


def add(list_index: int, target_id: int, fire_us: int, lane: int, duration_ms: int = 0) -> Record:
    return Record(OP_ADD, list_index, target_id, fire_us, lane, duration_ms)


def update(
    list_index: int, target_id: int, fire_us: int, lane: int, duration_ms: int = 0
) -> Record:
    return Record(OP_UPDATE, list_index, target_id, fire_us, lane, duration_ms)


def cancel(list_index: int, target_id: int) -> Record:
    return Record(OP_CANCEL, list_index, target_id)


class AppPlc:
    """The application loaded on the soft PLC, with gateway-side helpers."""

    def __init__(self, rt: Any) -> None:
        self.rt = rt
        self.regs: dict[str, Register] = {r.name: r for r in registers_of(rt.located)}
        self.image = rt.image
        self.sequence = 0
        self.heartbeat_value = 0

    # -- registers and bits ------------------------------------------------------------------
    def _words_of(self, reg: Register, values: Sequence[int]) -> list[int]:
        out: list[int] = []
        for v in values:
            v &= (1 << (16 * reg.words)) - 1
            out += [(v >> (16 * (reg.words - 1 - k))) & 0xFFFF for k in range(reg.words)]
        return out

    def write(self, name: str, values: int | Sequence[int], index: int = 0) -> None:
        """Write holding registers of ``name`` from element ``index`` on, as the gateway does."""
        reg = self.regs[name]
        vals = [values] if isinstance(values, int) else list(values)
        if reg.table != "holding register":
            raise ValueError(f"{name} is a {reg.table}, not a holding register")
        with self.rt.io_lock:
            self.image.write("holding_registers", reg.element(index), self._words_of(reg, vals))

    def read(self, name: str) -> list[int]:
        """All elements of a register variable, decoded (signed for INT types)."""
        reg = self.regs[name]
        with self.rt.io_lock:
            words = self.image.read("holding_registers", reg.first, reg.words * reg.count)
        out = []
        for i in range(reg.count):
            v = 0
            for w in words[i * reg.words : (i + 1) * reg.words]:
                v = (v << 16) | w
            bits = 16 * reg.words
            if reg.type_name in SIGNED and v >= 1 << (bits - 1):
                v -= 1 << bits
            out.append(v)
        return out

    def read1(self, name: str) -> int:
        return self.read(name)[0]

    def set_input(self, name: str, value: bool | Sequence[bool], index: int = 0) -> None:
        """Set physical input bits (%IX) in the image, as the I/O driver would."""
        reg = self.regs[name]
        vals = [value] if isinstance(value, bool) else list(value)
        if reg.table != "discrete input":
            raise ValueError(f"{name} is a {reg.table}, not a discrete input")
        with self.rt.io_lock:
            self.image.write("discrete_inputs", reg.element(index), vals)

    def outputs(self, name: str) -> list[bool]:
        """Output bits (%QX) as published at the end of the last scan."""
        reg = self.regs[name]
        with self.rt.io_lock:
            return self.image.read("coils", reg.first, reg.count)

    def cylinders(self) -> list[bool]:
        return self.outputs("CylinderValve")

    def nozzles(self) -> list[bool]:
        return self.outputs("NozzleValve")

    # -- gateway behaviour ------------------------------------------------------------------
    def beat(self) -> None:
        self.heartbeat_value = (self.heartbeat_value + 1) & 0xFFFF
        self.write("HeartbeatIn", self.heartbeat_value)

    def scan(self, n: int = 1, heartbeat: bool = True) -> None:
        """Run n scans; with ``heartbeat`` the gateway's heartbeat advances every 50 scans."""
        done = 0
        while done < n:
            step = min(50, n - done)
            if heartbeat:
                self.beat()
            self.rt.scan(step)
            done += step

    def scan_until(self, condition: Callable[[], bool], limit: int, heartbeat: bool = True) -> int:
        """Scan one at a time until ``condition()``; returns the number of scans. Fails at ``limit``."""
        for i in range(1, limit + 1):
            if heartbeat and i % 50 == 1:
                self.beat()
            self.rt.scan(1)
            if condition():
                return i
        raise AssertionError(f"condition not reached within {limit} scans")

    def command(self, bits: int) -> None:
        """Rising edge of CommandWord bits (one scan high, then low)."""
        self.write("CommandWord", bits)
        self.scan(1)
        self.write("CommandWord", 0)
        self.scan(1)

    def send(self, records: Sequence[Record], sequence: int | None = None) -> int:
        """Write one batch (one FC16 write of the whole MbxRequest) and return its sequence."""
        if sequence is None:
            self.sequence = self.sequence % 0xFFFF + 1
            sequence = self.sequence
        req = self.regs["MbxRequest"]
        words = [sequence, len(records)]
        for r in records:
            words += r.words()
        words += [0] * (req.count - len(words))
        self.write("MbxRequest", words)
        return sequence

    def transact(self, records: Sequence[Record]) -> list[int]:
        """Send a batch, scan once, check it was applied, return the result code per record."""
        seq = self.send(records)
        self.scan(1)
        res = self.read("MbxResult")
        assert res[0] == seq, f"batch {seq} not applied (MbxResult[0] = {res[0]})"
        assert res[1] == len(records)
        return res[2 : 2 + len(records)]

    def clock_us(self) -> int:
        return self.read1("PlcClockUs")

    def counters(self, list_index: int) -> dict[str, int]:
        c = self.read("ListCounters")
        return dict(zip(COUNTERS, c[7 * list_index : 7 * list_index + 7], strict=True))

    def outcomes(self) -> tuple[int, list[tuple[int, int, int, int]]]:
        """OutcomeRing as the gateway reads it: (outcomes since start, the entries the ring
        still holds, oldest first, each (outcome code, list, id, PLC us))."""
        g = self.rt.get
        size, header, entry = g("OutcomeRingSize"), g("OutcomeHeaderWords"), g("OutcomeEntryWords")
        words = self.read("OutcomeRing")
        total = (words[0] << 16) | words[1]
        held = min(total, size)
        out = []
        for k in range(held):
            e = (words[2] - held + k) % size
            w = words[header + e * entry : header + (e + 1) * entry]
            t = (w[4] << 48) | (w[5] << 32) | (w[6] << 16) | w[7]
            t -= (1 << 64) if t >= 1 << 63 else 0
            out.append((w[0], w[1], (w[2] << 16) | w[3], t))
        return total, out

    def mode(self) -> int:
        return self.read1("Mode")

    def fault(self) -> int:
        return self.read1("FaultCode")

    def pending(self) -> list[int]:
        return self.read("PendingCount")

    def start_auto(self) -> None:
        """Machine ready (E-stop ok, enabled, moving), gateway alive and clock synced, AUTO."""
        self.set_input("EStopOk", True)
        self.set_input("MachineEnable", True)
        self.set_input("MachineStopped", False)
        self.write("ClockSyncValid", 1)
        self.write("GatewaySession", 0x5A5A)
        self.scan(2)
        self.command(CMD_AUTO)
        assert self.mode() == MODE_AUTO, f"AUTO refused: StatusWord {self.read1('StatusWord'):#06x}"

    def start_manual(self) -> None:
        self.set_input("EStopOk", True)
        self.set_input("MachineEnable", True)
        self.set_input("MachineStopped", True)
        self.scan(2)
        self.command(CMD_MANUAL)
        assert self.mode() == MODE_MANUAL, (
            f"MANUAL refused: StatusWord {self.read1('StatusWord'):#06x}"
        )


def load_app(extra: Sequence[Path] = (), sources: Sequence[Path] | None = None) -> AppPlc:
    rt = load(
        [str(p) for p in (sources or SOFTPLC_SOURCES)] + [str(p) for p in extra], clock="virtual"
    )
    return AppPlc(rt)
