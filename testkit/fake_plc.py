"""A fake PLC for the tests and benchmarks of the gateway and clocksync (not used in production).

:class:`FakePlc` is a minimal Modbus TCP server implementing the mailbox protocol of
docs/plc-interface.md with fault injection (answers lost after the request was applied, slow
answers, restarts); tests use it where the real soft PLC cannot be made to misbehave on cue.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import struct
import time
from dataclasses import dataclass, field

from gateway.outcomes import (
    ENTRY_WORDS,
    HEADER_WORDS,
    OC_CLEARED,
    OC_FIRED,
    OC_MISSED,
    ring_size,
)
from plc.interface import (
    FIRE_TOLERANCE_US,
    LANES_PER_RANK,
    LIST_CAPACITY,
    LIST_COUNT,
    MBX_HEADER_WORDS,
    MBX_MAX_RECORDS,
    MBX_RECORD_WORDS,
    ListIndex,
    ManualResult,
    MbxOp,
    Mode,
    StatusBit,
    TargetResult,
)
from plclink.plcmap import OUTCOME_RING, PlcMap, int_to_words, words_to_int

logger = logging.getLogger(__name__)


def crc16(data: bytes) -> bytes:
    """Modbus RTU CRC, low byte first."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return bytes([crc & 0xFF, crc >> 8])


@dataclass
class _Loc:
    name: str
    area: str
    address: int
    count: int = 1
    type_name: str = "WORD"
    bit: int = 0


def fake_located() -> list[_Loc]:
    """A layout of the interface variables like the PLC program's (addresses made up here)."""
    return [
        _Loc("MbxRequest", "MW", 0, 122),
        _Loc("HeartbeatIn", "MW", 122),
        _Loc("ClockSyncValid", "MW", 123),
        _Loc("GatewaySession", "MW", 124),
        _Loc("ClockEchoRequest", "MW", 125),
        _Loc("CommandWord", "MW", 126),
        _Loc("ManualRequest", "MW", 127, 4),
        _Loc("LeadTimeUs", "MD", 0, 3, "DINT"),
        _Loc("MbxResult", "QW", 0, 14),
        _Loc("SessionEcho", "QW", 14),
        _Loc("ClockEchoReply", "QW", 15),
        _Loc("StatusWord", "QW", 16),
        _Loc("Mode", "QW", 17),
        _Loc("FaultCode", "QW", 18),
        _Loc("ManualResult", "QW", 19, 2),
        _Loc("PendingCount", "QW", 21, 3),
        _Loc("OutcomeRing", "QW", 32, 123),
        _Loc("ScanTimeUs", "MD", 10, 1, "DINT"),
        _Loc("ListCounters", "MD", 11, 21, "DINT"),
        _Loc("ShotCount", "MD", 40, 27, "DINT"),
        _Loc("ClockEchoUs", "ML", 0, 1, "LINT"),
        _Loc("PlcClockUs", "ML", 1, 1, "LINT"),
    ]


@dataclass
class FakeEntry:
    list_idx: int
    fire_us: int
    lane: int
    duration_ms: int


@dataclass
class FakeStats:
    accepted: dict[int, int] = field(default_factory=dict)  # id -> times ACCEPTED (this life)
    fired: dict[int, int] = field(default_factory=dict)  # id -> times fired (all lives)
    batches_applied: int = 0
    results: list[tuple[int, int, int]] = field(default_factory=list)  # (id, op, code)
    # every outcome written to the ring, this life: (E_TargetOutcome code, list, id, PLC us)
    outcomes: list[tuple[int, int, int, int]] = field(default_factory=list)
    # every write of MbxRequest over TCP: (monotonic s received, monotonic s answered, sequence
    # written, True when it overwrote a batch no scan had applied yet)
    mailbox_writes: list[tuple[float, float, int, bool]] = field(default_factory=list)


class FakePlc:
    """Modbus TCP fake of the PLC program's gateway interface (scan-based, 1 ms by default).

    Requests are applied between scans (one asyncio loop). Fault injection: ``lose_answers`` (the
    next n write requests are applied but never answered), ``answer_delay_s`` (slow PLC),
    ``mailbox_paused`` (scans do not apply MbxRequest, so a later batch overwrites it),
    ``restart()`` (memory and lists cleared, clock restarts), ``clock_step_us`` (clock jump).
    Like the application, it fires a due target only in AUTO (``mode`` 1) and unless ``hold_fire``
    (the actuators never ready); one that cannot fire is MISSED ``fire_tolerance_us`` after its
    fire time; SAFE (``mode`` 0) clears the lists. Unlike it, the fake has no lead times and fires
    a due target in AUTO however late its scan comes (its scans run on the test's event loop).
    Each outcome goes into ``OutcomeRing`` as the application writes it (gateway/outcomes.py).
    """

    fire_tolerance_us = FIRE_TOLERANCE_US

    def __init__(
        self,
        cycle_s: float = 0.001,
        clock_offset_us: int = 0,
        clock_drift_ppm: float = 0.0,
        list_size: int = LIST_CAPACITY,
    ) -> None:
        self.map = PlcMap.from_located(fake_located(), "fake PLC")
        self.cycle_s = cycle_s
        self.clock_offset_us = clock_offset_us
        self.clock_drift_ppm = clock_drift_ppm
        self.list_size = list_size
        self.regs = [0] * 8192
        self.lose_answers = 0
        self.answer_delay_s = 0.0
        self.mailbox_paused = False  # scans leave MbxRequest alone (later writes overwrite it)
        self.hold_fire = False  # due targets cannot fire (MISSED after the tolerance)
        self.stats = FakeStats()
        self.port = 0
        self.restarts = 0
        self._rtu_fd: int | None = None
        self.mode = Mode.AUTO  # the real application needs inputs and a command for that
        self._t0_ns = time.monotonic_ns()
        self._server: asyncio.Server | None = None
        self._scan_task: asyncio.Task[None] | None = None
        self._writers: set[asyncio.StreamWriter] = set()
        self._tasks: set[asyncio.Task[None]] = set()
        self._reset_memory()

    # -- clock -----------------------------------------------------------------------------
    def plc_clock_us(self, t_ns: int | None = None) -> int:
        t = (time.monotonic_ns() if t_ns is None else t_ns) - self._t0_ns
        return self.clock_offset_us + int(t * (1 + self.clock_drift_ppm * 1e-6) / 1000)

    # -- registers ---------------------------------------------------------------------------
    def get(self, name: str, index: int = 0) -> int:
        reg = self.map[name]
        a = reg.element(index)
        return words_to_int(self.regs[a : a + reg.words], reg.signed)

    def set(self, name: str, value: int, index: int = 0) -> None:
        reg = self.map[name]
        a = reg.element(index)
        self.regs[a : a + reg.words] = int_to_words(value, reg.words)

    def _reset_memory(self) -> None:
        self.regs = [0] * 8192
        self.lists: list[dict[int, FakeEntry]] = [{}, {}, {}]
        self.done_ids: set[int] = set()
        self.last_seq = 0
        self.last_manual = 0
        self.heartbeat_last = 0
        self.outcome_count = 0
        self.outcome_next = 0

    def _outcome(self, code: int, list_idx: int, tid: int, t: int) -> None:
        """Append one entry to OutcomeRing (F_OutcomeAppend), when the program has one."""
        self.stats.outcomes.append((code, list_idx, tid, t))
        if OUTCOME_RING not in self.map.regs:
            return
        reg = self.map[OUTCOME_RING]
        size = ring_size(reg.length)
        base = reg.address + HEADER_WORDS + self.outcome_next * ENTRY_WORDS
        self.regs[base : base + ENTRY_WORDS] = [
            code,
            list_idx,
            *int_to_words(tid, 2),
            *int_to_words(t, 4),
        ]
        self.outcome_count = (self.outcome_count + 1) % (1 << 32)
        self.outcome_next = (self.outcome_next + 1) % size
        self.regs[reg.address : reg.address + 3] = [
            *int_to_words(self.outcome_count, 2),
            self.outcome_next,
        ]

    def restart(self) -> None:
        """A cold restart: memory to 0, lists empty, the clock starts again from its offset."""
        self.restarts += 1
        self.stats.accepted = {}
        self.stats.outcomes = []
        self._reset_memory()
        self._t0_ns = time.monotonic_ns()
        for w in list(self._writers):
            w.close()

    # -- scan ------------------------------------------------------------------------------
    def scan(self) -> None:
        t = self.plc_clock_us()
        self.set("PlcClockUs", t)
        token = self.get("ClockEchoRequest")
        if token != self.get("ClockEchoReply"):
            self.set("ClockEchoUs", t)
            self.set("ClockEchoReply", token)
        self.set("SessionEcho", self.get("GatewaySession"))
        seq = self.get("MbxRequest", 0)
        if seq != 0 and seq != self.last_seq and not self.mailbox_paused:
            self._apply_batch(seq, t)
        if self.mode == Mode.SAFE:  # lists cleared, as the application does
            for li, entries in enumerate(self.lists):
                for tid in entries:
                    self._outcome(OC_CLEARED, li, tid, t)
                self.done_ids.update(entries)
                entries.clear()
        for li, entries in enumerate(self.lists):
            for tid, e in list(entries.items()):
                if e.fire_us > t:
                    continue
                if self.mode == Mode.AUTO and not self.hold_fire:
                    self.stats.fired[tid] = self.stats.fired.get(tid, 0) + 1
                    self._outcome(OC_FIRED, li, tid, t)
                elif t > e.fire_us + self.fire_tolerance_us:
                    self._outcome(OC_MISSED, li, tid, t)
                else:
                    continue  # due, not fired yet: tried again next scan
                del entries[tid]
                self.done_ids.add(tid)
            self.set("PendingCount", len(entries), li)
        mid = self.get("ManualRequest", 0)
        if mid != self.last_manual:
            self.last_manual = mid
            self.set("ManualResult", mid, 0)
            self.set("ManualResult", ManualResult.RUNNING, 1)
        self.set("Mode", self.mode)
        valid = self.get("ClockSyncValid")
        self.set(
            "StatusWord", StatusBit.HEARTBEAT_OK | (StatusBit.CLOCK_SYNC_VALID if valid else 0)
        )

    def _apply_batch(self, seq: int, t: int) -> None:
        self.last_seq = seq
        n = min(self.get("MbxRequest", 1), MBX_MAX_RECORDS)
        base = self.map["MbxRequest"].address + MBX_HEADER_WORDS
        codes = []
        for i in range(n):
            r = self.regs[base + MBX_RECORD_WORDS * i : base + MBX_RECORD_WORDS * (i + 1)]
            op, li = r[0], r[1]
            tid = words_to_int(r[2:4], False)
            fire = words_to_int(r[4:8], True)
            lane, dur = r[8], r[9]
            codes.append(self._apply_record(op, li, tid, fire, lane, dur, t))
            self.stats.results.append((tid, op, codes[-1]))
        self.set("MbxResult", seq, 0)
        self.set("MbxResult", n, 1)
        for i in range(MBX_MAX_RECORDS):
            self.set("MbxResult", codes[i] if i < n else TargetResult.NONE, 2 + i)
        self.stats.batches_applied += 1

    def _apply_record(
        self, op: int, li: int, tid: int, fire: int, lane: int, dur: int, t: int
    ) -> int:
        if li >= LIST_COUNT or lane >= LANES_PER_RANK or op not in set(MbxOp):
            return TargetResult.INVALID
        entries = self.lists[li]
        if op in (MbxOp.ADD, MbxOp.UPDATE) and self.mode != Mode.AUTO:
            return TargetResult.NOT_AUTO
        if op == MbxOp.ADD:
            if tid in entries:  # pending: same content again is DUPLICATE, other content INVALID
                e = entries[tid]
                same = (e.fire_us, e.lane, e.duration_ms) == (fire, lane, self._dur(li, dur))
                return TargetResult.DUPLICATE if same else TargetResult.INVALID
            if tid in self.done_ids:
                return TargetResult.DUPLICATE
            if fire < t:
                return TargetResult.LATE
            if len(entries) >= self.list_size:
                return TargetResult.FULL
            entries[tid] = FakeEntry(li, fire, lane, self._dur(li, dur))
            self.stats.accepted[tid] = self.stats.accepted.get(tid, 0) + 1
            return TargetResult.ACCEPTED
        if tid not in entries:
            return TargetResult.DUPLICATE if tid in self.done_ids else TargetResult.INVALID
        if op == MbxOp.UPDATE:
            if fire < t:
                return TargetResult.LATE
            entries[tid] = FakeEntry(li, fire, lane, self._dur(li, dur))
            return TargetResult.UPDATED
        del entries[tid]
        self.done_ids.add(tid)
        return TargetResult.CANCELLED

    @staticmethod
    def _dur(li: int, dur: int) -> int:
        """A record's duration counts for the sprayers only (a stamp's stroke is the PLC's)."""
        return dur if li == ListIndex.SPRAY else 0

    async def _scan_loop(self) -> None:
        next_t = time.monotonic()
        while True:
            self.scan()
            next_t += self.cycle_s
            await asyncio.sleep(max(0.0, next_t - time.monotonic()))

    # -- server ----------------------------------------------------------------------------
    async def start(self, port: int = 0) -> int:
        self._server = await asyncio.start_server(self._handle, "127.0.0.1", port)
        self.port = self._server.sockets[0].getsockname()[1]
        self._scan_task = asyncio.create_task(self._scan_loop())
        return self.port

    async def stop(self) -> None:
        if self._scan_task is not None:
            self._scan_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._scan_task
        for w in list(self._writers):
            w.close()
        for t in list(self._tasks):
            t.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
            self._server = None

    async def _handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self._writers.add(writer)
        task = asyncio.current_task()
        if task is not None:
            self._tasks.add(task)
        try:
            while True:
                head = await reader.readexactly(7)
                tid, _pid, length, uid = struct.unpack(">HHHB", head)
                pdu = await reader.readexactly(length - 1)
                t_rx = time.monotonic()
                if self.answer_delay_s:
                    await asyncio.sleep(self.answer_delay_s)
                mbx = self._mailbox_write(pdu)
                resp = self._pdu(pdu)
                if pdu[0] in (6, 16, 23) and self.lose_answers > 0:
                    self.lose_answers -= 1
                    continue
                writer.write(struct.pack(">HHHB", tid, 0, len(resp) + 1, uid) + resp)
                if mbx is not None:
                    self.stats.mailbox_writes.append((t_rx, time.monotonic(), *mbx))
                await writer.drain()
        except (asyncio.IncompleteReadError, ConnectionError, OSError, asyncio.CancelledError):
            pass
        finally:
            self._writers.discard(writer)
            self._tasks.discard(task)  # type: ignore[arg-type]
            writer.close()

    # -- RTU ---------------------------------------------------------------------------------
    def start_rtu(self, device: str, device_id: int = 1) -> None:
        """Serve Modbus RTU on a (pseudo-)terminal too; frames are delimited by their length."""
        import os
        import termios
        import tty

        fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(fd)
        attrs = termios.tcgetattr(fd)
        attrs[3] &= ~termios.ECHO
        termios.tcsetattr(fd, termios.TCSANOW, attrs)
        self._rtu_fd = fd
        self._rtu_id = device_id
        self._rtu_buf = b""
        asyncio.get_running_loop().add_reader(fd, self._rtu_readable)

    def stop_rtu(self) -> None:
        import os

        fd = getattr(self, "_rtu_fd", None)
        if fd is not None:
            asyncio.get_running_loop().remove_reader(fd)
            os.close(fd)
            self._rtu_fd = None

    def _rtu_readable(self) -> None:
        import os

        try:
            self._rtu_buf += os.read(self._rtu_fd, 4096)
        except BlockingIOError:
            return
        while len(self._rtu_buf) >= 8:
            buf = self._rtu_buf
            fc = buf[1]
            if fc == 16:
                n = 9 + buf[6] if len(buf) >= 7 else 9
            elif fc == 23:
                n = 13 + buf[10] if len(buf) >= 11 else 13
            else:
                n = 8
            if len(buf) < n:
                return
            frame, self._rtu_buf = buf[:n], buf[n:]
            if crc16(frame[:-2]) != frame[-2:]:
                self._rtu_buf = b""  # garbage: resynchronise on the next frame
                return
            if frame[0] != self._rtu_id:
                continue  # another device on the bus: stay silent
            asyncio.get_running_loop().create_task(self._rtu_answer(frame))

    async def _rtu_answer(self, frame: bytes) -> None:
        import os

        if self.answer_delay_s:
            await asyncio.sleep(self.answer_delay_s)
        pdu = frame[1:-2]
        resp = self._pdu(pdu)
        if pdu[0] in (6, 16, 23) and self.lose_answers > 0:
            self.lose_answers -= 1
            return
        out = bytes([frame[0]]) + resp
        if self._rtu_fd is not None:
            os.write(self._rtu_fd, out + crc16(out))

    def _mailbox_write(self, pdu: bytes) -> tuple[int, bool] | None:
        """(sequence, overwrites an unapplied batch) when ``pdu`` writes MbxRequest, else None."""
        at = {16: 1, 23: 5}.get(pdu[0])
        if at is None or len(pdu) < at + 2 + 5:
            return None
        (addr,) = struct.unpack(">H", pdu[at : at + 2])
        if addr != self.map["MbxRequest"].address:
            return None
        (seq,) = struct.unpack(">H", pdu[at + 5 : at + 7] if pdu[0] == 23 else pdu[6:8])
        held = self.get("MbxRequest", 0)
        return seq, held not in (0, self.last_seq) and held != seq

    def _pdu(self, pdu: bytes) -> bytes:
        fc = pdu[0]
        if fc == 3:
            addr, count = struct.unpack(">HH", pdu[1:5])
            if count > 125 or addr + count > len(self.regs):
                return bytes([0x83, 3])
            vals = self.regs[addr : addr + count]
            return bytes([3, 2 * count]) + struct.pack(f">{count}H", *vals)
        if fc == 6:
            addr, val = struct.unpack(">HH", pdu[1:5])
            self.regs[addr] = val
            return pdu[:5]
        if fc == 16:
            addr, count = struct.unpack(">HH", pdu[1:5])
            if count > 123:
                return bytes([0x90, 3])
            vals = struct.unpack(f">{count}H", pdu[6 : 6 + 2 * count])
            self.regs[addr : addr + count] = list(vals)
            return pdu[:5]
        if fc == 23:  # read/write: the write first, then the read, between the same two scans
            raddr, rcount, waddr, wcount = struct.unpack(">HHHH", pdu[1:9])
            if rcount > 125 or wcount > 121 or raddr + rcount > len(self.regs):
                return bytes([0x97, 3])
            vals = struct.unpack(f">{wcount}H", pdu[10 : 10 + 2 * wcount])
            self.regs[waddr : waddr + wcount] = list(vals)
            out = self.regs[raddr : raddr + rcount]
            return bytes([23, 2 * rcount]) + struct.pack(f">{rcount}H", *out)
        return bytes([fc | 0x80, 1])
