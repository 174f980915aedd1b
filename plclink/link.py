"""The Modbus link to one PLC: TCP, RTU (pyserial) or in process, one request at a time, typed
errors.

Every request goes through :class:`PlcLink` which serialises them with an asyncio lock (RTU
cannot interleave; on TCP it keeps clocksync's timing clean) and turns every pymodbus failure
into :class:`LinkError`. Reconnection (with backoff) is the caller's loop: ``await link.connect()``
until it returns True.

The in-process transport (``ModbusTarget(kind="inproc", handler=...)``) hands each request PDU to
a Modbus application layer in the same process (the soft PLC's
``plc.runtime.modbus_pdu.PduHandler``) after half the round trip ``latency_s`` on the event loop's
clock and returns its answer after the other half: a virtual-time run (``demo.virtual``) then
drives the same link code, exclusive sections and error handling as a TCP link, on simulated
time.
"""

from __future__ import annotations

import asyncio
import logging
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from pymodbus.client import AsyncModbusSerialClient
from pymodbus.exceptions import ModbusException
from pymodbus.framer import FramerType

from plclink.pc_clock import now_ns

logger = logging.getLogger(__name__)


class LinkError(ConnectionError):
    """The PLC did not answer, answered an exception, or the connection is down."""


@dataclass(frozen=True)
class ModbusTarget:
    """Where the PLC is.

    ``kind`` ``"tcp"`` (``host``, ``port``), ``"rtu"`` (``device``, ``baudrate``) or ``"inproc"``:
    ``handler`` is an object with ``handle(pdu: bytes) -> bytes`` (a Modbus application layer in
    this process), reached after ``latency_s`` / 2 each way (s, on the event loop's clock).
    """

    kind: Literal["tcp", "rtu", "inproc"] = "tcp"
    host: str = "127.0.0.1"
    port: int = 5020
    device: str = ""
    baudrate: int = 115200
    device_id: int = 1
    timeout_s: float = 0.2
    handler: Any = field(default=None, compare=False, repr=False)
    latency_s: float = 150e-6

    def describe(self) -> str:
        if self.kind == "tcp":
            return f"modbus tcp {self.host}:{self.port} id {self.device_id}"
        if self.kind == "inproc":
            return f"modbus in process ({self.latency_s * 1e6:.0f} us round trip)"
        return f"modbus rtu {self.device} {self.baudrate} baud id {self.device_id}"

    @classmethod
    def parse(cls, text: str, **kw: object) -> ModbusTarget:
        """``HOST:PORT`` for TCP or ``rtu:DEVICE[@BAUD]`` for RTU."""
        if text.startswith("rtu:"):
            dev, _, baud = text[4:].partition("@")
            return cls(kind="rtu", device=dev, baudrate=int(baud or 115200), **kw)  # type: ignore[arg-type]
        host, sep, port = text.rpartition(":")
        if not sep or not port.isdigit():
            raise ValueError(f"--modbus {text!r}: expected HOST:PORT or rtu:DEVICE[@BAUD]")
        return cls(kind="tcp", host=host, port=int(port), **kw)  # type: ignore[arg-type]


class _TcpProtocol(asyncio.Protocol):
    """The socket side of :class:`_TcpMaster`: collects bytes, completes the waiting future
    with the first whole answer (MBAP length), reports a lost connection to it."""

    def __init__(self) -> None:
        self.transport: asyncio.Transport | None = None
        self.buf = b""
        self.waiter: asyncio.Future[bytes] | None = None
        self.closed = False

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def data_received(self, data: bytes) -> None:
        buf = self.buf + data if self.buf else data
        if len(buf) >= 6:
            length = buf[4] << 8 | buf[5]
            need = 6 + length
            w = self.waiter
            if not 2 <= length <= 260:  # not a Modbus answer: fail now, not at the timeout
                if w is not None and not w.done():
                    w.set_exception(ModbusException(f"bad MBAP length {length}"))
                self.buf = b""
                return
            if len(buf) >= need:
                frame, buf = buf[:need], buf[need:]
                if w is not None and not w.done():
                    w.set_result(frame)
                # else: an answer nobody waits for (its request timed out): the master closes
        self.buf = buf

    def connection_lost(self, exc: Exception | None) -> None:
        self.closed = True
        w = self.waiter
        if w is not None and not w.done():
            w.set_exception(OSError("connection closed by the PLC"))


class _PduMaster:
    """A master that sends one PDU and returns the answer's PDU (``request``); :class:`PlcLink`
    builds the PDUs itself for these (pymodbus' serial client has its own methods)."""

    connected: bool

    async def connect(self) -> bool:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    async def request(self, device_id: int, pdu: bytes) -> bytes:
        """Send one PDU, return the answer's PDU (raises ModbusException, OSError, TimeoutError)."""
        raise NotImplementedError


def _check_answer(pdu: bytes, body: bytes) -> None:
    """Raise ModbusException for an exception answer or an answer to another function code."""
    if not body:
        raise ModbusException("empty answer")
    if body[0] == pdu[0] | 0x80:
        raise ModbusException(f"exception {body[1] if len(body) > 1 else '?'}")
    if body[0] != pdu[0]:
        raise ModbusException(f"answer function code {body[0]}, expected {pdu[0]}")


class _TcpMaster(_PduMaster):
    """A lean Modbus TCP master: one request at a time, transaction ids checked.

    pymodbus' client spends about 170 us of CPU per request (transaction manager, PDU classes,
    framer) and asyncio's streams still about 130 us (two ``readexactly``, a timeout context);
    this master writes the frame and awaits one future that the protocol completes with the
    whole answer: about 40 us. Any failure (timeout, exception answer, a wrong transaction id,
    a cancel mid-request) closes the connection, so a late answer can never be taken for the
    next request's.
    """

    def __init__(self, host: str, port: int, timeout_s: float) -> None:
        self.host, self.port, self.timeout_s = host, port, timeout_s
        self._proto: _TcpProtocol | None = None
        self._tid = 0

    @property
    def connected(self) -> bool:
        p = self._proto
        return p is not None and not p.closed and p.transport is not None

    async def connect(self) -> bool:
        loop = asyncio.get_running_loop()
        try:
            async with asyncio.timeout(self.timeout_s * 5):
                _, self._proto = await loop.create_connection(_TcpProtocol, self.host, self.port)
        except (OSError, TimeoutError) as exc:
            logger.debug("connect %s:%d failed: %s", self.host, self.port, exc)
            return False
        return True

    def close(self) -> None:
        p, self._proto = self._proto, None
        if p is not None and p.transport is not None:
            p.transport.close()

    async def request(self, device_id: int, pdu: bytes) -> bytes:
        """Send one PDU, return the answer's PDU (raises ModbusException, OSError, TimeoutError)."""
        p = self._proto
        if p is None or p.closed or p.transport is None:
            raise ModbusException("not connected")
        self._tid = self._tid % 65535 + 1
        tid = self._tid
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[bytes] = loop.create_future()
        p.waiter = fut
        timer = loop.call_later(self.timeout_s, _expire, fut)
        ok = False
        try:
            p.transport.write(struct.pack(">HHHB", tid, 0, len(pdu) + 1, device_id) + pdu)
            frame = await fut
            r_tid, r_pid = struct.unpack_from(">HH", frame)
            body = frame[7:]
            if r_tid != tid or r_pid != 0:
                raise ModbusException(f"answer to transaction {r_tid}, expected {tid}")
            _check_answer(pdu, body)
            ok = True
            return body
        finally:
            timer.cancel()
            p.waiter = None
            if not ok:
                self.close()


class _InprocMaster(_PduMaster):
    """The in-process transport (see the module text): ``handler.handle(pdu)`` half a round trip
    after the request, its answer half a round trip later. A request cancelled on the way is
    either not served (first half) or served with its answer lost (second half), as on a wire;
    any failure closes the connection, as the TCP master does."""

    def __init__(self, handler: Any, latency_s: float) -> None:
        if not callable(getattr(handler, "handle", None)):
            raise ValueError(f"inproc Modbus target: handler {handler!r} has no handle(pdu)")
        self.handler = handler
        self.half_s = latency_s / 2.0
        self.connected = False

    async def connect(self) -> bool:
        self.connected = True
        return True

    def close(self) -> None:
        self.connected = False

    async def request(self, device_id: int, pdu: bytes) -> bytes:
        if not self.connected:
            raise ModbusException("not connected")
        ok = False
        try:
            await asyncio.sleep(self.half_s)
            body = self.handler.handle(bytes(pdu))
            await asyncio.sleep(self.half_s)
            _check_answer(pdu, body)
            ok = True
            return body
        finally:
            if not ok:
                self.close()


def _expire(fut: asyncio.Future[bytes]) -> None:
    if not fut.done():
        fut.set_exception(TimeoutError("no answer from the PLC"))


def _registers(body: bytes, count: int) -> list[int]:
    if len(body) < 2 or body[1] != 2 * count or len(body) < 2 + 2 * count:
        raise ModbusException(f"{len(body)}-byte answer, expected {count} registers")
    return list(struct.unpack(f">{count}H", body[2 : 2 + 2 * count]))


class PlcLink:
    """One Modbus master connection; all methods raise :class:`LinkError` on any failure."""

    def __init__(self, target: ModbusTarget) -> None:
        self.target = target
        self._client: AsyncModbusSerialClient | _PduMaster | None = None
        self._lock = asyncio.Lock()
        self.requests = 0
        self.failures = 0

    @property
    def connected(self) -> bool:
        return self._client is not None and bool(self._client.connected)

    def _make_client(self) -> AsyncModbusSerialClient | _PduMaster:
        t = self.target
        if t.kind == "tcp":
            return _TcpMaster(t.host, t.port, t.timeout_s)
        if t.kind == "inproc":
            return _InprocMaster(t.handler, t.latency_s)
        return AsyncModbusSerialClient(
            t.device,
            framer=FramerType.RTU,
            baudrate=t.baudrate,
            timeout=t.timeout_s,
            retries=0,
            reconnect_delay=0,
        )

    async def connect(self) -> bool:
        await self.close()
        client = self._make_client()
        try:
            ok = await client.connect()
        except (OSError, ModbusException) as exc:
            logger.debug("connect %s failed: %s", self.target.describe(), exc)
            ok = False
        if not ok:
            client.close()
            return False
        self._client = client
        logger.info("connected to %s", self.target.describe())
        return True

    async def close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None

    def _fail(self, what: str, exc: object) -> LinkError:
        self.failures += 1
        return LinkError(f"{self.target.describe()}: {what}: {exc}")

    def exclusive(self) -> _Exclusive:
        """``async with link.exclusive() as raw:`` several requests with nothing in between
        (clocksync's exchange: another master request between its polls would widen the
        bracket). ``raw`` has the same read/read_timed/write methods."""
        return _Exclusive(self)

    async def read(self, address: int, count: int) -> list[int]:
        """FC3 read of ``count`` holding registers (count <= 125)."""
        async with self._lock:
            return await self._read(address, count)

    async def read_timed(self, address: int, count: int) -> tuple[list[int], int, int]:
        """Like :meth:`read`; also the PC clock (the running loop's, ns) just before sending and
        after the answer."""
        async with self._lock:
            return await self._read_timed(address, count)

    async def read_coils(self, address: int, count: int) -> list[bool]:
        """FC1 read of ``count`` coils."""
        async with self._lock:
            client = self._client_or_fail()
            try:
                if isinstance(client, _PduMaster):
                    body = await client.request(
                        self.target.device_id, struct.pack(">BHH", 1, address, count)
                    )
                    if len(body) < 2 + (count + 7) // 8:
                        raise ModbusException(f"{len(body)}-byte answer for {count} coils")
                    return [bool(body[2 + i // 8] >> (i % 8) & 1) for i in range(count)]
                rr = await client.read_coils(address, count=count, device_id=self.target.device_id)
            except (TimeoutError, ModbusException, OSError) as exc:
                raise self._fail(f"read coils {address}+{count}", exc) from None
            if rr.isError():
                raise self._fail(f"read coils {address}+{count}", rr)
            return [bool(b) for b in rr.bits[:count]]

    async def write(self, address: int, values: Sequence[int]) -> None:
        """FC16 write (one request, applied by the PLC between two scans)."""
        async with self._lock:
            await self._write(address, values)

    async def write_read(
        self, write_address: int, values: Sequence[int], read_address: int, count: int
    ) -> list[int]:
        """FC23: write ``values`` (<= 121 registers) then read ``count`` registers, one request.

        The PLC performs the write before the read, both between the same two scans, so the
        read shows what the PLC published *before* this write was applied."""
        async with self._lock:
            return await self._write_read(write_address, values, read_address, count)

    def _client_or_fail(self) -> AsyncModbusSerialClient | _PduMaster:
        client = self._client
        if client is None or not client.connected:
            raise LinkError(f"{self.target.describe()}: not connected")
        self.requests += 1
        return client

    async def _read(self, address: int, count: int) -> list[int]:
        regs, _, _ = await self._read_timed(address, count)
        return regs

    async def _read_timed(self, address: int, count: int) -> tuple[list[int], int, int]:
        client = self._client_or_fail()
        t0 = now_ns()
        if isinstance(client, _PduMaster):
            try:
                body = await client.request(
                    self.target.device_id, struct.pack(">BHH", 3, address, count)
                )
                regs = _registers(body, count)
            except (TimeoutError, ModbusException, OSError) as exc:
                raise self._fail(f"read {address}+{count}", exc) from None
            return regs, t0, now_ns()
        try:
            rr = await client.read_holding_registers(
                address, count=count, device_id=self.target.device_id
            )
        except (TimeoutError, ModbusException, OSError) as exc:
            raise self._fail(f"read {address}+{count}", exc) from None
        t1 = now_ns()
        if rr.isError():
            raise self._fail(f"read {address}+{count}", rr)
        return list(rr.registers), t0, t1

    async def _write(self, address: int, values: Sequence[int]) -> None:
        client = self._client_or_fail()
        if isinstance(client, _PduMaster):
            words = [int(v) & 0xFFFF for v in values]
            n = len(words)
            try:
                await client.request(
                    self.target.device_id,
                    struct.pack(f">BHHB{n}H", 16, address, n, 2 * n, *words),
                )
            except (TimeoutError, ModbusException, OSError) as exc:
                raise self._fail(f"write {address}+{n}", exc) from None
            return
        try:
            rr = await client.write_registers(
                address, [int(v) & 0xFFFF for v in values], device_id=self.target.device_id
            )
        except (TimeoutError, ModbusException, OSError) as exc:
            raise self._fail(f"write {address}+{len(values)}", exc) from None
        if rr.isError():
            raise self._fail(f"write {address}+{len(values)}", rr)

    async def _write_read(
        self, write_address: int, values: Sequence[int], read_address: int, count: int
    ) -> list[int]:
        client = self._client_or_fail()
        what = f"write {write_address}+{len(values)} read {read_address}+{count}"
        if isinstance(client, _PduMaster):
            words = [int(v) & 0xFFFF for v in values]
            n = len(words)
            pdu = struct.pack(
                f">BHHHHB{n}H", 23, read_address, count, write_address, n, 2 * n, *words
            )
            try:
                return _registers(await client.request(self.target.device_id, pdu), count)
            except (TimeoutError, ModbusException, OSError) as exc:
                raise self._fail(what, exc) from None
        try:
            rr = await client.readwrite_registers(
                read_address=read_address,
                read_count=count,
                write_address=write_address,
                values=[int(v) & 0xFFFF for v in values],
                device_id=self.target.device_id,
            )
        except (TimeoutError, ModbusException, OSError) as exc:
            raise self._fail(what, exc) from None
        if rr.isError():
            raise self._fail(what, rr)
        regs = list(rr.registers)
        if len(regs) < count:
            raise self._fail(what, f"{len(regs)} registers in the answer, expected {count}")
        return regs[:count]


class _Exclusive:
    def __init__(self, link: PlcLink) -> None:
        self._link = link

    async def __aenter__(self) -> _Exclusive:
        await self._link._lock.acquire()
        return self

    async def __aexit__(self, *exc: object) -> None:
        self._link._lock.release()

    async def read(self, address: int, count: int) -> list[int]:
        return await self._link._read(address, count)

    async def read_timed(self, address: int, count: int) -> tuple[list[int], int, int]:
        return await self._link._read_timed(address, count)

    async def write(self, address: int, values: Sequence[int]) -> None:
        await self._link._write(address, values)
