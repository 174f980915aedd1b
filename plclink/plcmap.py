"""Modbus addresses of the PLC interface, read from the ST declarations (never a second table).

The names and meaning are fixed by docs/plc-interface.md; the addresses are whatever the located
variables of the PLC program say. :func:`PlcMap.from_st` parses the program with the soft PLC's
parser (``plc.runtime.load``); :func:`PlcMap.from_located` takes its ``located`` list directly.
OpenPLC's map (plc/runtime/README.md): %QW n -> holding n, %MW n -> 1024+n, %MD n -> 2048+2n,
%ML n -> 4096+4n, multi-word values high word first.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from plc.interface import MBX_HEADER_WORDS, MBX_MAX_RECORDS, MBX_RECORD_WORDS

logger = logging.getLogger(__name__)

GATEWAY_WRITES = (
    "MbxRequest",
    "HeartbeatIn",
    "ClockSyncValid",
    "GatewaySession",
    "ClockEchoRequest",
    "CommandWord",
    "LeadTimeUs",
    "ManualRequest",
)
PLC_WRITES = (
    "MbxResult",
    "SessionEcho",
    "ClockEchoReply",
    "ClockEchoUs",
    "PlcClockUs",
    "StatusWord",
    "Mode",
    "FaultCode",
    "ManualResult",
    "ScanTimeUs",
    "ListCounters",
    "PendingCount",
    "ShotCount",
)
REQUIRED = GATEWAY_WRITES + PLC_WRITES
ACTUATOR_TIMING = ("CylExtendMs", "CylRetractMs", "NozzleMinOffMs")
"""Written from the unit file at connect when the program has them (optional)."""
OUTPUT_COILS = ("CylinderValve", "NozzleValve")
"""Coils read for the status (optional: a program without them reports no outputs)."""
OUTCOME_RING = "OutcomeRing"
"""The PLC's ring of target outcomes (optional: without it no fired / missed fates; see
gateway/outcomes.py)."""


class Located(Protocol):
    name: str
    area: str
    address: int
    count: int
    type_name: str


@dataclass(frozen=True)
class Reg:
    """One located variable as holding registers: ``address``, ``words`` per element, ``count``."""

    name: str
    address: int
    words: int
    count: int
    signed: bool

    @property
    def length(self) -> int:
        return self.words * self.count

    def element(self, index: int) -> int:
        if not 0 <= index < self.count:
            raise IndexError(f"{self.name}[{index}] outside 0..{self.count - 1}")
        return self.address + index * self.words


_SIGNED = {"INT", "DINT", "LINT", "SINT"}


class PlcMapError(ValueError):
    pass


@dataclass(frozen=True)
class PlcMap:
    regs: dict[str, Reg]
    source: str = ""
    coils: dict[str, tuple[int, int]] = field(default_factory=dict)
    """Output coils the status reports (CylinderValve, NozzleValve): name -> (address, count)."""
    scan_period_us: int | None = None
    """Interval of the PLC program's fastest task (from its CONFIGURATION), None if unknown."""

    def __getitem__(self, name: str) -> Reg:
        return self.regs[name]

    @classmethod
    def from_located(cls, located: Iterable[Any], source: str = "") -> PlcMap:
        """Build from located variables (``plc.runtime.LocatedVar``: name, area, address, bit,
        type_name, count), mapped with the soft PLC's ``modbus_map`` (OpenPLC's map)."""
        from plc.runtime import modbus_map

        regs: dict[str, Reg] = {}
        coils: dict[str, tuple[int, int]] = {}
        for point in modbus_map(list(located)):
            if point.table == "coils" and str(point.name).split(".")[-1] in OUTPUT_COILS:
                coils[str(point.name).split(".")[-1]] = (int(point.address), int(point.count))
            if point.table != "holding_registers" or point.words == 0:
                continue
            bare = str(point.name).split(".")[-1]
            elem_type = str(point.type_name).upper().rsplit(" OF ", 1)[-1].strip()
            for want in (*REQUIRED, *ACTUATOR_TIMING, OUTCOME_RING):
                if bare.lower() == want.lower():
                    regs[want] = Reg(
                        want,
                        int(point.address),
                        int(point.words),
                        int(point.count) // int(point.words),
                        elem_type in _SIGNED,
                    )
        missing = [n for n in REQUIRED if n not in regs]
        if missing:
            raise PlcMapError(
                f"{source or 'located variables'}: the PLC program lacks located variables "
                f"{missing} (expected per docs/plc-interface.md)"
            )
        mbx = regs["MbxRequest"]
        if mbx.count < MBX_HEADER_WORDS + MBX_RECORD_WORDS * MBX_MAX_RECORDS:
            want = MBX_HEADER_WORDS + MBX_RECORD_WORDS * MBX_MAX_RECORDS
            raise PlcMapError(f"{source}: MbxRequest has {mbx.count} words, expected >= {want}")
        return cls(regs, source, coils)

    @classmethod
    def from_st(cls, paths: Sequence[str | Path]) -> PlcMap:
        """Parse the PLC program with the soft PLC's parser and take its located variables."""
        from plc.runtime import load  # the soft PLC's parser: the single source of addresses

        rt = load([str(p) for p in paths])
        pmap = cls.from_located(rt.located, source=", ".join(str(p) for p in paths))
        return dataclasses.replace(
            pmap, scan_period_us=min((t.interval_us for t in rt.tasks), default=None)
        )

    def read_blocks(self, names: Sequence[str], max_gap: int = 16) -> list[tuple[int, int]]:
        """Coalesce the registers of ``names`` into FC3 reads of at most 125 registers."""
        spans = sorted(
            (self.regs[n].address, self.regs[n].address + self.regs[n].length) for n in names
        )
        blocks: list[list[int]] = []
        for lo, hi in spans:
            if blocks and lo - blocks[-1][1] <= max_gap and hi - blocks[-1][0] <= 125:
                blocks[-1][1] = max(blocks[-1][1], hi)
            else:
                blocks.append([lo, hi])
        return [(lo, hi - lo) for lo, hi in blocks]


def words_to_int(words: Sequence[int], signed: bool) -> int:
    """High word first (OpenPLC order)."""
    value = 0
    for w in words:
        value = (value << 16) | (int(w) & 0xFFFF)
    if signed and words and value >= 1 << (16 * len(words) - 1):
        value -= 1 << (16 * len(words))
    return value


def int_to_words(value: int, n: int) -> list[int]:
    value &= (1 << (16 * n)) - 1
    return [(value >> (16 * (n - 1 - i))) & 0xFFFF for i in range(n)]


class RegisterView:
    """Values of a set of registers read in blocks: ``view.get(name, index)``."""

    def __init__(self, pmap: PlcMap, blocks: dict[int, list[int]]) -> None:
        self._map = pmap
        self._words: dict[int, int] = {}
        for start, regs in blocks.items():
            for i, w in enumerate(regs):
                self._words[start + i] = w

    def get(self, name: str, index: int = 0) -> int:
        reg = self._map[name]
        addr = reg.element(index)
        return words_to_int([self._words[addr + k] for k in range(reg.words)], reg.signed)

    def array(self, name: str) -> list[int]:
        return [self.get(name, i) for i in range(self._map[name].count)]
