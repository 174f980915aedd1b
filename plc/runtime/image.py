"""Process image and located variables (OpenPLC's Modbus address map)."""

from __future__ import annotations

from dataclasses import dataclass

# sizes as in OpenPLC v3 (BUFFER_SIZE 1024): 8192 bits, 1024 words per area
N_BITS = 8192
N_INPUT_REGISTERS = 1024
N_HOLDING_REGISTERS = 8192  # %QW 0-1023, %MW 1024-2047, %MD 2048-4095, %ML 4096-8191

TABLES = ("coils", "discrete_inputs", "input_registers", "holding_registers")


@dataclass(frozen=True, slots=True)
class LocatedVar:
    """A variable declared ``AT %..``.

    area: IX QX IW QW MW MD ML; address: byte (X areas) or element index; bit: for X areas;
    count: number of consecutive elements (> 1 for located arrays).
    """

    name: str
    area: str
    address: int
    bit: int | None
    type_name: str
    count: int = 1


@dataclass(frozen=True, slots=True)
class ModbusPoint:
    """Where a located variable appears over Modbus.

    table: coils | discrete_inputs | input_registers | holding_registers; address: first
    Modbus address (0-based); count: number of bits or registers it spans; words: registers per
    element (1, 2 or 4; 0 for bits). Multi-register values are high word first.
    """

    name: str
    table: str
    address: int
    count: int
    type_name: str
    words: int
    area: str


_TABLE = {
    "IX": "discrete_inputs",
    "QX": "coils",
    "IW": "input_registers",
    "QW": "holding_registers",
    "MW": "holding_registers",
    "MD": "holding_registers",
    "ML": "holding_registers",
}
_BASE = {"IX": 0, "QX": 0, "IW": 0, "QW": 0, "MW": 1024, "MD": 2048, "ML": 4096}
_WORDS = {"IX": 0, "QX": 0, "IW": 1, "QW": 1, "MW": 1, "MD": 2, "ML": 4}


# Located outputs: the program's (see program_owned)
OUTPUT_AREAS = ("QX", "QW")


def program_owned(located: list[LocatedVar]) -> dict[str, bytearray]:
    """Which Modbus addresses belong to the program: per table (coils, holding registers), a
    mask with 1 at every address a located output (%QX, %QW) occupies.

    The rule (docs/softplc.md, "Outputs belong to the program"): a variable located in an output
    area is the program's output: it alone writes it, and a Modbus write that touches one of its
    addresses is refused (exception 2) and changes nothing. The PC's side of the interface is
    memory (%MW, %MD, %ML), which the program reads and a master writes; inputs (%IX, %IW)
    cannot be written over Modbus at all.
    """
    masks = {"coils": bytearray(N_BITS), "holding_registers": bytearray(N_HOLDING_REGISTERS)}
    for p in modbus_map([lv for lv in located if lv.area in OUTPUT_AREAS]):
        masks[p.table][p.address : p.address + p.count] = b"\x01" * p.count
    return masks


def modbus_map(located: list[LocatedVar]) -> list[ModbusPoint]:
    """Located variables -> Modbus points with OpenPLC's map (see README), sorted by address."""
    out = []
    for lv in located:
        w = _WORDS[lv.area]
        if w == 0:
            addr = lv.address * 8 + (lv.bit or 0)
            cnt = lv.count
        else:
            addr = _BASE[lv.area] + lv.address * w
            cnt = lv.count * w
        out.append(ModbusPoint(lv.name, _TABLE[lv.area], addr, cnt, lv.type_name, w, lv.area))
    out.sort(key=lambda p: (p.table, p.address))
    return out


class ProcessImage:
    """The Modbus-visible memory of the soft PLC, one Python list per table.

    Registers hold unsigned 16-bit values, bits hold bools. Take ``Runtime.io_lock`` around
    reads and writes that must be consistent with a scan.
    """

    def __init__(self) -> None:
        self.coils: list[bool] = [False] * N_BITS
        self.discrete_inputs: list[bool] = [False] * N_BITS
        self.input_registers: list[int] = [0] * N_INPUT_REGISTERS
        self.holding_registers: list[int] = [0] * N_HOLDING_REGISTERS

    def table(self, name: str) -> list:
        if name not in TABLES:
            raise KeyError(f"unknown table {name!r} (expected one of {', '.join(TABLES)})")
        return getattr(self, name)

    def read(self, table: str, address: int, count: int) -> list:
        """Values of ``count`` elements from ``address``; IndexError if outside the table."""
        t = self.table(table)
        if count < 0 or address < 0 or address + count > len(t):
            raise IndexError(f"{table} {address}..{address + count - 1} outside 0..{len(t) - 1}")
        return t[address : address + count]

    def write(self, table: str, address: int, values: list) -> None:
        """Store values from ``address``; IndexError if outside, ValueError if a value is bad."""
        t = self.table(table)
        n = len(values)
        if address < 0 or address + n > len(t):
            raise IndexError(f"{table} {address}..{address + n - 1} outside 0..{len(t) - 1}")
        if table in ("coils", "discrete_inputs"):
            t[address : address + n] = [bool(v) for v in values]
        else:
            for v in values:
                if not isinstance(v, int) or not 0 <= v <= 0xFFFF:
                    raise ValueError(f"register value {v!r} outside 0..65535")
            t[address : address + n] = list(values)
