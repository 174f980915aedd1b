"""Modbus application layer of the soft PLC: one request PDU in, one response PDU out.

``PduHandler.handle(pdu)`` serves the function codes OpenPLC serves plus FC 22 and 23 against a
runtime's process image (``plc.runtime.image.ProcessImage``, OpenPLC's layout), under the
runtime's ``io_lock`` so that a request lands entirely between two scans. The transports
(``plc.runtime.modbus_server``: Modbus TCP and Modbus RTU) only frame and unframe.

Checks in the order of the Modbus application protocol (v1.1b3, section 7): function code
(exception 1), then count, byte count and value (exception 3), then address range (exception
2); an internal error answers exception 4 and is logged. The request is never able to stop the
runtime.

Outputs belong to the program: a write (FC 5, 6, 15, 16, 22, or the write of FC 23) that touches
an address of a located output (%QX, %QW; ``plc.runtime.image.program_owned``) is refused with
exception 2 and writes nothing, so a client can neither change what the program reads back nor
what the outputs show between scans. OpenPLC v3 accepts such a write (docs/softplc.md).

Written for speed: the gateway's mailbox pipeline sends about two requests per millisecond, and
every microsecond spent here is taken from the scan thread by the GIL. No allocation beyond the
response and the value lists, no per-request objects.
"""

from __future__ import annotations

import logging
import struct
import threading
import time
from dataclasses import dataclass
from typing import Any

from .image import N_BITS, N_HOLDING_REGISTERS, N_INPUT_REGISTERS, program_owned

logger = logging.getLogger(__name__)

__all__ = [
    "EXC_DEVICE_FAILURE",
    "EXC_ILLEGAL_ADDRESS",
    "EXC_ILLEGAL_FUNCTION",
    "EXC_ILLEGAL_VALUE",
    "PduHandler",
    "ServerStats",
]

# Table sizes (OpenPLC v3: BUFFER_SIZE 1024 bytes of bits, 1024 words per word area).
BIT_TABLE_SIZE = N_BITS
INPUT_REGISTER_TABLE_SIZE = N_INPUT_REGISTERS
HOLDING_TABLE_SIZE = N_HOLDING_REGISTERS

# Protocol limits (Modbus application protocol v1.1b3, 6.1-6.17).
MAX_READ_BITS = 2000
MAX_WRITE_BITS = 1968
MAX_READ_REGISTERS = 125
MAX_WRITE_REGISTERS = 123
MAX_RW_WRITE_REGISTERS = 121

EXC_ILLEGAL_FUNCTION = 1
EXC_ILLEGAL_ADDRESS = 2
EXC_ILLEGAL_VALUE = 3
EXC_DEVICE_FAILURE = 4

FC_READ_COILS = 1
FC_READ_DISCRETE = 2
FC_READ_HOLDING = 3
FC_READ_INPUT = 4
FC_WRITE_COIL = 5
FC_WRITE_REGISTER = 6
FC_WRITE_COILS = 15
FC_WRITE_REGISTERS = 16
FC_MASK_WRITE = 22
FC_READ_WRITE = 23

_HH = struct.Struct(">HH")
_HHB = struct.Struct(">HHB")
_HHH = struct.Struct(">HHH")
_HHHHB = struct.Struct(">HHHHB")


@dataclass
class ServerStats:
    """Counters of what the server has answered (read them under no lock; ints are atomic)."""

    requests: int = 0
    exceptions: int = 0
    errors: int = 0
    refused_writes: int = 0  # writes to a program-owned output, answered exception 2
    # transports (plc.runtime.modbus_server)
    framing_errors: int = 0  # TCP headers that are not Modbus, RTU frames dropped
    connections: int = 0  # TCP connections accepted
    refused: int = 0  # TCP connections closed at once: max_connections reached
    idle_closed: int = 0  # TCP connections closed by the idle timeout
    paused: int = 0  # times a TCP connection was not read: its replies above high water


def _exception(fc: int, code: int) -> bytes:
    return bytes(((fc & 0x7F) | 0x80, code))


def _pack_bits(bits: list[Any]) -> bytes:
    out = bytearray((len(bits) + 7) // 8)
    for i, b in enumerate(bits):
        if b:
            out[i >> 3] |= 1 << (i & 7)
    return bytes(out)


def _end_of(mask: bytearray) -> int:
    """One past the last address set in ``mask`` (0 when none is)."""
    last = mask.rfind(1)
    return last + 1


def _unpack_bits(payload: bytes, count: int) -> list[bool]:
    return [bool(payload[i >> 3] >> (i & 7) & 1) for i in range(count)]


class PduHandler:
    """Serves request PDUs against ``rt.image`` under ``rt.io_lock``."""

    def __init__(self, rt: Any, stats: ServerStats | None = None) -> None:
        image = rt.image
        self.lock: threading.RLock = rt.io_lock
        self.stats = stats if stats is not None else ServerStats()
        # the image's own lists, in OpenPLC's layout (holding registers cover %QW, %MW, %MD, %ML)
        self._co: list[Any] = image.table("coils")
        self._di: list[Any] = image.table("discrete_inputs")
        self._ir: list[int] = image.table("input_registers")
        self._hr: list[int] = image.table("holding_registers")
        self._serve = {
            FC_READ_COILS: self._read_coils,
            FC_READ_DISCRETE: self._read_discrete,
            FC_READ_HOLDING: self._read_holding,
            FC_READ_INPUT: self._read_input,
            FC_WRITE_COIL: self._write_coil,
            FC_WRITE_REGISTER: self._write_register,
            FC_WRITE_COILS: self._write_coils,
            FC_WRITE_REGISTERS: self._write_registers,
            FC_MASK_WRITE: self._mask_write,
            FC_READ_WRITE: self._read_write,
        }
        if len(self._co) != BIT_TABLE_SIZE or len(self._hr) != HOLDING_TABLE_SIZE:
            raise ValueError("the process image does not have OpenPLC's table sizes")
        # the program's outputs (%QX, %QW located variables): a write touching one is refused
        owned = program_owned(list(getattr(rt, "located", ())))
        self._co_owned = owned["coils"]
        self._hr_owned = owned["holding_registers"]
        self._co_owned_end = _end_of(self._co_owned)
        self._hr_owned_end = _end_of(self._hr_owned)
        self._refusal_logged_at = -1e9

    def handle(self, pdu: bytes) -> bytes:
        """The response PDU (an exception response for a bad request). ``pdu`` is not empty."""
        self.stats.requests += 1
        fc = pdu[0]
        serve = self._serve.get(fc)
        try:
            if serve is None:
                resp = _exception(fc, EXC_ILLEGAL_FUNCTION)
            else:
                resp = serve(pdu)
        except Exception:  # noqa: BLE001 - a request must never stop the server
            logger.exception("internal error serving function code %d", fc)
            self.stats.errors += 1
            resp = _exception(fc, EXC_DEVICE_FAILURE)
        if resp[0] & 0x80:
            self.stats.exceptions += 1
        return resp

    def _touches_output(self, owned: bytearray, owned_end: int, address: int, count: int) -> bool:
        return address < owned_end and 1 in owned[address : address + count]

    def _refuse(self, pdu: bytes, table: str, address: int, count: int) -> bytes:
        """Exception 2 for a write that touches a program-owned output; nothing is written."""
        self.stats.refused_writes += 1
        now = time.monotonic()
        if now - self._refusal_logged_at >= 10.0:  # a flood of them is one line per 10 s
            self._refusal_logged_at = now
            logger.warning(
                "refused a Modbus write (function code %d) to %s %d..%d: a located output of "
                "the program (%d refused so far)",
                pdu[0],
                table,
                address,
                address + count - 1,
                self.stats.refused_writes,
            )
        return _exception(pdu[0], EXC_ILLEGAL_ADDRESS)

    # -- reads -------------------------------------------------------------------------------
    def _read_bits(self, pdu: bytes, table: list[Any]) -> bytes:
        if len(pdu) != 5:
            return _exception(pdu[0], EXC_ILLEGAL_VALUE)
        address, count = _HH.unpack_from(pdu, 1)
        if not 1 <= count <= MAX_READ_BITS:
            return _exception(pdu[0], EXC_ILLEGAL_VALUE)
        if address + count > BIT_TABLE_SIZE:
            return _exception(pdu[0], EXC_ILLEGAL_ADDRESS)
        with self.lock:
            bits = table[address : address + count]
        data = _pack_bits(bits)
        return bytes((pdu[0], len(data))) + data

    def _read_coils(self, pdu: bytes) -> bytes:
        return self._read_bits(pdu, self._co)

    def _read_discrete(self, pdu: bytes) -> bytes:
        return self._read_bits(pdu, self._di)

    def _read_words(self, pdu: bytes, table: list[int]) -> bytes:
        if len(pdu) != 5:
            return _exception(pdu[0], EXC_ILLEGAL_VALUE)
        address, count = _HH.unpack_from(pdu, 1)
        if not 1 <= count <= MAX_READ_REGISTERS:
            return _exception(pdu[0], EXC_ILLEGAL_VALUE)
        if address + count > len(table):
            return _exception(pdu[0], EXC_ILLEGAL_ADDRESS)
        with self.lock:
            words = table[address : address + count]
        return struct.pack(f">BB{count}H", pdu[0], 2 * count, *words)

    def _read_holding(self, pdu: bytes) -> bytes:
        return self._read_words(pdu, self._hr)

    def _read_input(self, pdu: bytes) -> bytes:
        return self._read_words(pdu, self._ir)

    # -- writes ------------------------------------------------------------------------------
    def _write_coil(self, pdu: bytes) -> bytes:
        if len(pdu) != 5:
            return _exception(pdu[0], EXC_ILLEGAL_VALUE)
        address, value = _HH.unpack_from(pdu, 1)
        if value not in (0x0000, 0xFF00):
            return _exception(pdu[0], EXC_ILLEGAL_VALUE)
        if address >= BIT_TABLE_SIZE:
            return _exception(pdu[0], EXC_ILLEGAL_ADDRESS)
        if self._co_owned[address]:
            return self._refuse(pdu, "coil", address, 1)
        with self.lock:
            self._co[address] = value == 0xFF00
        return bytes(pdu)

    def _write_register(self, pdu: bytes) -> bytes:
        if len(pdu) != 5:
            return _exception(pdu[0], EXC_ILLEGAL_VALUE)
        address, value = _HH.unpack_from(pdu, 1)
        if address >= HOLDING_TABLE_SIZE:
            return _exception(pdu[0], EXC_ILLEGAL_ADDRESS)
        if self._hr_owned[address]:
            return self._refuse(pdu, "holding register", address, 1)
        with self.lock:  # write, then read back in the same critical section
            self._hr[address] = value
            back = self._hr[address]
        return struct.pack(">BHH", pdu[0], address, back)

    def _write_coils(self, pdu: bytes) -> bytes:
        if len(pdu) < 6:
            return _exception(pdu[0], EXC_ILLEGAL_VALUE)
        address, count, byte_count = _HHB.unpack_from(pdu, 1)
        if (
            not 1 <= count <= MAX_WRITE_BITS
            or byte_count != (count + 7) // 8
            or len(pdu) != 6 + byte_count
        ):
            return _exception(pdu[0], EXC_ILLEGAL_VALUE)
        if address + count > BIT_TABLE_SIZE:
            return _exception(pdu[0], EXC_ILLEGAL_ADDRESS)
        if self._touches_output(self._co_owned, self._co_owned_end, address, count):
            return self._refuse(pdu, "coils", address, count)
        bits = _unpack_bits(pdu[6:], count)
        with self.lock:
            self._co[address : address + count] = bits
        return struct.pack(">BHH", pdu[0], address, count)

    def _write_registers(self, pdu: bytes) -> bytes:
        if len(pdu) < 6:
            return _exception(pdu[0], EXC_ILLEGAL_VALUE)
        address, count, byte_count = _HHB.unpack_from(pdu, 1)
        if (
            not 1 <= count <= MAX_WRITE_REGISTERS
            or byte_count != 2 * count
            or len(pdu) != 6 + byte_count
        ):
            return _exception(pdu[0], EXC_ILLEGAL_VALUE)
        if address + count > HOLDING_TABLE_SIZE:
            return _exception(pdu[0], EXC_ILLEGAL_ADDRESS)
        if self._touches_output(self._hr_owned, self._hr_owned_end, address, count):
            return self._refuse(pdu, "holding registers", address, count)
        words = struct.unpack_from(f">{count}H", pdu, 6)
        with self.lock:
            self._hr[address : address + count] = words
        return struct.pack(">BHH", pdu[0], address, count)

    def _mask_write(self, pdu: bytes) -> bytes:
        if len(pdu) != 7:
            return _exception(pdu[0], EXC_ILLEGAL_VALUE)
        address, and_mask, or_mask = _HHH.unpack_from(pdu, 1)
        if address >= HOLDING_TABLE_SIZE:
            return _exception(pdu[0], EXC_ILLEGAL_ADDRESS)
        if self._hr_owned[address]:
            return self._refuse(pdu, "holding register", address, 1)
        with self.lock:
            cur = self._hr[address]
            self._hr[address] = (cur & and_mask) | (or_mask & ~and_mask & 0xFFFF)
        return bytes(pdu)

    def _read_write(self, pdu: bytes) -> bytes:
        """FC 23: the write first, then the read, in one critical section (between two scans)."""
        if len(pdu) < 10:
            return _exception(pdu[0], EXC_ILLEGAL_VALUE)
        r_addr, r_count, w_addr, w_count, byte_count = _HHHHB.unpack_from(pdu, 1)
        if (
            not 1 <= r_count <= MAX_READ_REGISTERS
            or not 1 <= w_count <= MAX_RW_WRITE_REGISTERS
            or byte_count != 2 * w_count
            or len(pdu) != 10 + byte_count
        ):
            return _exception(pdu[0], EXC_ILLEGAL_VALUE)
        if r_addr + r_count > HOLDING_TABLE_SIZE or w_addr + w_count > HOLDING_TABLE_SIZE:
            return _exception(pdu[0], EXC_ILLEGAL_ADDRESS)
        if self._touches_output(self._hr_owned, self._hr_owned_end, w_addr, w_count):
            return self._refuse(pdu, "holding registers", w_addr, w_count)  # nor the read
        words = struct.unpack_from(f">{w_count}H", pdu, 10)
        hr = self._hr
        with self.lock:
            hr[w_addr : w_addr + w_count] = words
            back = hr[r_addr : r_addr + r_count]
        return struct.pack(f">BB{r_count}H", pdu[0], 2 * r_count, *back)
