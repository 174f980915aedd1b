"""Modbus TCP and RTU server of the soft PLC, with OpenPLC's address map.

The server reads and writes the runtime's process image (``rt.image``) while it holds
``rt.io_lock``, so every request lands between two scans. Tables and their sizes (as OpenPLC v3):

==================  =========================  ======================================
Modbus table        addresses                  ST area
==================  =========================  ======================================
discrete inputs     0 .. 8191                  %IX b.x at b*8+x
coils               0 .. 8191                  %QX b.x at b*8+x
input registers     0 .. 1023                  %IW n
holding registers   0 .. 1023                  %QW n
holding registers   1024 .. 2047               %MW n at 1024+n
holding registers   2048 .. 4095               %MD n at 2048+2n (high word first)
holding registers   4096 .. 8191               %ML n at 4096+4n (high word first)
==================  =========================  ======================================

Inside the tables, an address that no located variable maps reads as 0 until a master writes
it; a write to it is accepted and kept in the image (it reads back) but no variable sees it. An
address beyond a table gets exception 2 (illegal data address). A bad count or byte count gets exception 3 (illegal data
value). Writes to %QX/%QW are accepted as OpenPLC does, and the program overwrites them at the end
of its next scan. A request is never able to stop the runtime: whatever goes wrong while serving
it becomes a Modbus exception (4, device failure, for an internal error) and a log line.

The application layer (function codes, checks, the lock) is ``plc.runtime.modbus_pdu``; this
module frames it: Modbus TCP (MBAP header, several outstanding transactions per connection, one
asyncio task per connection) and Modbus RTU (pyserial; a frame ends at its own length or at a
silence of 3.5 characters, CRC checked). Both are our own rather than pymodbus' server, which
took about three times the CPU per request (see docs/softplc.md, "Performance"): the soft PLC's
server shares the GIL with the scan thread, so its cost shows up as scan jitter and round-trip
time.
"""

from __future__ import annotations

import asyncio
import logging
import struct
import threading
import time
from contextlib import suppress
from typing import Any

from pymodbus.framer import FramerRTU

from .modbus_pdu import PduHandler, ServerStats

logger = logging.getLogger(__name__)

__all__ = ["ModbusServer", "ServerStats"]

_MBAP = struct.Struct(">HHHB")
# Modbus TCP ADU: 7 header bytes + at most 253 PDU bytes. A longer frame with a plausible header is
# still read whole and answered (exception 3 for its count) rather than left to desynchronise
# the stream; a length beyond this bound is not Modbus.
MAX_TCP_LENGTH = 1024


class _TcpConnection(asyncio.Protocol):
    """One Modbus TCP connection: every complete frame of the buffer is answered, in order.

    A header that is not Modbus (protocol id other than 0, a length outside 2..1024) cannot be
    resynchronised inside the stream: what is buffered is dropped without an answer and the
    connection stays open for the next frame.
    """

    def __init__(self, handler: PduHandler) -> None:
        self.handler = handler
        self.buf = b""
        self.transport: asyncio.Transport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def data_received(self, data: bytes) -> None:
        buf = self.buf + data if self.buf else data
        out = []
        pos, n = 0, len(buf)
        handle = self.handler.handle
        while n - pos >= 7:
            tid, proto, length, unit = _MBAP.unpack_from(buf, pos)
            if proto != 0 or not 2 <= length <= MAX_TCP_LENGTH:
                logger.debug("dropping %d bytes: not a Modbus TCP frame", n - pos)
                pos = n
                break
            end = pos + 6 + length
            if end > n:
                break
            resp = handle(buf[pos + 7 : end])
            out.append(_MBAP.pack(tid, 0, len(resp) + 1, unit) + resp)
            pos = end
        self.buf = buf[pos:] if pos < n else b""
        if out and self.transport is not None:
            self.transport.write(out[0] if len(out) == 1 else b"".join(out))


def _rtu_request_size(buf: bytes | bytearray) -> int | None:
    """Length of the RTU request frame at the start of ``buf`` (address, PDU, CRC), from its
    function code and byte count; None when more bytes are needed to tell, 0 when the function
    code is not one the server knows (the frame then ends at the line's silence)."""
    if len(buf) < 2:
        return None
    fc = buf[1]
    if fc in (1, 2, 3, 4, 5, 6):
        return 8
    if fc == 22:
        return 10
    if fc in (15, 16):
        return None if len(buf) < 7 else 9 + buf[6]
    if fc == 23:
        return None if len(buf) < 11 else 13 + buf[10]
    return 0


def _crc_ok(frame: bytes) -> bool:
    return FramerRTU.compute_CRC(frame[:-2]) == (frame[-2] << 8 | frame[-1])


def _with_crc(frame: bytes) -> bytes:
    return frame + FramerRTU.compute_CRC(frame).to_bytes(2, "big")


class _RtuServer:
    """Modbus RTU slave on a serial device, in its own thread (pyserial, blocking reads).

    A frame ends at its own length (known from the function code and byte count), so requests
    that arrive back to back (a pseudo-terminal, a master that sends right after a broadcast) are
    each served; a frame of an unknown function code ends at a silence of 3.5 characters (at
    least 1.75 ms, as the standard fixes above 19200 baud) and, when its CRC is good and it is
    addressed to us, gets exception 1. A bad CRC drops what is buffered. Only ``device_id`` is
    answered; id 0 is a broadcast: applied, never answered.
    """

    def __init__(self, handler: PduHandler, device: str, baud: int, device_id: int) -> None:
        import serial  # pyserial: only needed when RTU is served

        self.handler = handler
        self.device_id = device_id
        self.silence_s = max(3.5 * 11 / baud, 0.00175)
        self.port = serial.Serial(device, baudrate=baud, timeout=0.05)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="modbus-rtu", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout_s: float) -> None:
        self._stop.set()
        self._thread.join(timeout_s)
        with suppress(Exception):
            self.port.close()

    def _serve_frame(self, frame: bytes) -> None:
        dev = frame[0]
        if dev != self.device_id and dev != 0:
            return  # another slave's: silent, as on an RS-485 line
        pdu = frame[1:-2]
        resp = self.handler.handle(pdu)
        if dev != 0:
            self.port.write(_with_crc(bytes((dev,)) + resp))

    def _run(self) -> None:
        buf = b""
        last_rx = time.monotonic()
        port = self.port
        while not self._stop.is_set():
            try:
                timeout = self.silence_s if buf else 0.05
                if port.timeout != timeout:  # pyserial reconfigures the line on every set
                    port.timeout = timeout
                chunk = port.read(port.in_waiting or 1)
            except Exception as exc:  # noqa: BLE001 - the line went away: log, keep trying
                if self._stop.is_set():
                    return
                logger.warning("Modbus RTU read failed: %s", exc)
                time.sleep(0.1)
                continue
            now = time.monotonic()
            if chunk:
                if buf and now - last_rx > self.silence_s * 4:
                    buf = b""  # a stale fragment of an earlier frame
                buf += chunk
                last_rx = now
            elif buf:
                # silence: whatever is buffered is one frame (an unknown function code) or junk
                if len(buf) >= 4 and _crc_ok(buf) and _rtu_request_size(buf) == 0:
                    self._serve_frame(buf)
                buf = b""
                continue
            while buf:
                size = _rtu_request_size(buf)
                if size is None or size == 0 or len(buf) < size:
                    break
                frame, buf = buf[:size], buf[size:]
                if not _crc_ok(frame):
                    logger.debug("Modbus RTU: bad CRC, dropping %d bytes", len(frame) + len(buf))
                    buf = b""
                    break
                try:
                    self._serve_frame(frame)
                except Exception:  # noqa: BLE001 - a request must never stop the server
                    logger.exception("Modbus RTU: could not answer")


class ModbusServer:
    """Serve a runtime over Modbus TCP and/or Modbus RTU from a background thread.

    Parameters
    ----------
    rt
        The ``Runtime`` whose process image is served.
    host, port
        TCP endpoint; ``port=None`` disables TCP. Defaults to 127.0.0.1:5020. ``port=0`` binds a
        free port (read it back from ``tcp_address`` after ``start``).
    rtu_device
        Serial device for Modbus RTU (e.g. ``/dev/ttyUSB0`` or a pseudo-terminal); None disables.
    baud
        RTU baud rate. Defaults to 115200.
    device_id
        RTU device (slave) id, 1..247; requests to other ids get no answer (as on RS-485);
        id 0 is a broadcast (writes applied, no answer). TCP answers every unit id.
    """

    def __init__(
        self,
        rt: Any,
        *,
        host: str = "127.0.0.1",
        port: int | None = 5020,
        rtu_device: str | None = None,
        baud: int = 115200,
        device_id: int = 1,
    ) -> None:
        if port is not None and not 0 <= port <= 65535:
            raise ValueError(f"port={port}: expected 0..65535")
        if not 1 <= device_id <= 247:
            raise ValueError(f"device_id={device_id}: expected 1..247")
        if baud <= 0:
            raise ValueError(f"baud={baud}: expected a positive baud rate")
        if port is None and rtu_device is None:
            raise ValueError("nothing to serve: give a TCP port or an RTU device")
        self.rt = rt
        self.host = host
        self.port = port
        self.rtu_device = rtu_device
        self.baud = baud
        self.device_id = device_id
        self.tcp_handler = PduHandler(rt)
        self.rtu_handler = PduHandler(rt)
        self.tcp_address: tuple[str, int] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._tcp: asyncio.Server | None = None
        self._rtu: _RtuServer | None = None
        self._ready = threading.Event()
        self._start_error: BaseException | None = None
        self._stop_event: asyncio.Event | None = None

    @property
    def stats(self) -> ServerStats:
        """Requests and exceptions over both transports."""
        a, b = self.tcp_handler.stats, self.rtu_handler.stats
        return ServerStats(
            requests=a.requests + b.requests,
            exceptions=a.exceptions + b.exceptions,
            errors=a.errors + b.errors,
        )

    def start(self, timeout_s: float = 10.0) -> None:
        """Start serving in a daemon thread; return once listening (or raise why not)."""
        if self._thread is not None:
            raise RuntimeError("server already started")
        self._thread = threading.Thread(target=self._thread_main, name="modbus-server", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            raise TimeoutError(f"Modbus server did not start within {timeout_s} s")
        if self._start_error is not None:
            raise RuntimeError(f"Modbus server failed to start: {self._start_error}") from (
                self._start_error
            )

    def stop(self, timeout_s: float = 10.0) -> None:
        """Stop serving and join the threads (idempotent)."""
        if self._thread is None:
            return
        loop, ev = self._loop, self._stop_event
        if loop is not None and ev is not None and not loop.is_closed():
            with suppress(RuntimeError):
                loop.call_soon_threadsafe(ev.set)
        self._thread.join(timeout_s)
        self._thread = None

    def __enter__(self) -> ModbusServer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _thread_main(self) -> None:
        try:
            asyncio.run(self._serve())
        except Exception as exc:  # noqa: BLE001 - reported to start() and logged
            logger.exception("Modbus server thread ended with an error")
            self._start_error = exc
            self._ready.set()

    async def _serve(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._stop_event = asyncio.Event()
        try:
            if self.port is not None:
                handler = self.tcp_handler
                self._tcp = await self._loop.create_server(
                    lambda: _TcpConnection(handler), self.host, self.port, reuse_address=True
                )
                bound = self._tcp.sockets[0].getsockname()
                self.tcp_address = (str(bound[0]), int(bound[1]))
                logger.info("Modbus TCP serving on %s:%d", *self.tcp_address)
            if self.rtu_device is not None:
                self._rtu = _RtuServer(self.rtu_handler, self.rtu_device, self.baud, self.device_id)
                self._rtu.start()
                logger.info(
                    "Modbus RTU serving on %s at %d baud, device id %d",
                    self.rtu_device,
                    self.baud,
                    self.device_id,
                )
        except Exception as exc:  # noqa: BLE001 - reported to start()
            where = [f"TCP {self.host}:{self.port}"] if self.port is not None else []
            where += [f"RTU {self.rtu_device}"] if self.rtu_device is not None else []
            self._start_error = RuntimeError(f"{' and '.join(where)}: {exc}")
            self._ready.set()
            await self._shutdown()
            return
        self._ready.set()
        await self._stop_event.wait()
        await self._shutdown()
        logger.info("Modbus server stopped")

    async def _shutdown(self) -> None:
        if self._tcp is not None:
            self._tcp.close()
            with suppress(Exception):
                await asyncio.wait_for(self._tcp.wait_closed(), 2.0)
            self._tcp = None
        if self._rtu is not None:
            self._rtu.stop(5.0)
            self._rtu = None
