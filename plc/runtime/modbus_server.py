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
value). A write to an address of a located output (%QX, %QW) is refused with exception 2: the
outputs belong to the program (OpenPLC accepts it; docs/softplc.md). A request is never able to
stop the runtime: whatever goes wrong while serving it becomes a Modbus exception (4, device
failure, for an internal error) and a log line.

The application layer (function codes, checks, the lock) is ``plc.runtime.modbus_pdu``; this
module frames it: Modbus TCP (MBAP header, several outstanding transactions per connection, one
asyncio task per connection) and Modbus RTU (pyserial; a frame ends at its own length or at a
silence of 3.5 characters, CRC checked). Both are our own rather than pymodbus' server, which
took about three times the CPU per request (see docs/softplc.md, "Performance"): the soft PLC's
server shares the GIL with the scan thread, so its cost shows up as scan jitter and round-trip
time.

Limits of the TCP server (``TcpLimits``, ``softplc serve`` options; docs/softplc.md): at most
``max_connections`` connections (one more is closed at once), an idle timeout, back-pressure (a
connection whose unread replies pass ``write_high_water`` is not read until they drain below
``write_low_water``) and a fixed input buffer per connection, so a client that sends and never
reads costs the server at most ``TcpLimits.bytes_per_connection`` bytes. A TCP frame longer
than the Modbus maximum (260 bytes) is a framing error; an RTU burst longer than 256 bytes
without a frame, or a bad CRC, drops everything up to the line's next silence.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
import struct
import threading
import time
from contextlib import suppress
from dataclasses import dataclass
from typing import Any

from pymodbus.framer import FramerRTU

from .modbus_pdu import PduHandler, ServerStats

logger = logging.getLogger(__name__)

__all__ = ["ModbusServer", "ServerStats", "TcpLimits"]

_MBAP = struct.Struct(">HHHB")
# Modbus TCP ADU: the 7-byte MBAP header and at most 253 PDU bytes (Modbus messaging on TCP/IP
# v1.0b, 4.1): the header's length field (unit id + PDU) is 2..254. A header outside that is a
# framing error.
MAX_TCP_ADU = 260
MAX_TCP_LENGTH = MAX_TCP_ADU - 6
# Responses are handed to the transport in batches of about this many bytes, so a burst of
# pipelined requests is not turned into one unbounded write (back-pressure is checked per batch).
_FLUSH_BYTES = 2048


@dataclass(frozen=True, slots=True)
class TcpLimits:
    """Resource limits of the Modbus TCP server (every one configurable; see docs/softplc.md).

    max_connections
        Connections served at once; one more is accepted by the kernel and closed at once by the
        server (counted in ``ServerStats.refused``).
    idle_timeout_s
        A connection that completes no request for this long is closed (``idle_closed``);
        0 disables the timeout.
    write_high_water, write_low_water
        Back-pressure: when the replies a connection has not taken (the transport's write buffer,
        beyond what the kernel's socket buffers hold) exceed ``write_high_water`` bytes, the
        server stops reading that connection; it resumes once they drain below
        ``write_low_water``.
    input_buffer
        Bytes of requests buffered per connection (a fixed buffer the socket is read into; at
        least one maximal ADU, 260 bytes).

    Memory per connection is bounded by ``input_buffer + write_high_water`` plus one batch of
    replies (about 2.3 KiB) and the connection's objects.
    """

    max_connections: int = 16
    idle_timeout_s: float = 60.0
    write_high_water: int = 64 * 1024
    write_low_water: int = 16 * 1024
    input_buffer: int = 4096

    def __post_init__(self) -> None:
        if self.max_connections < 1:
            raise ValueError(f"max_connections={self.max_connections}: expected >= 1")
        if not self.idle_timeout_s >= 0:  # also NaN
            raise ValueError(f"idle_timeout_s={self.idle_timeout_s}: expected >= 0 (0 = never)")
        if self.write_high_water < 1 or not 0 <= self.write_low_water <= self.write_high_water:
            raise ValueError(
                f"write_high_water={self.write_high_water}, write_low_water="
                f"{self.write_low_water}: expected 0 <= low <= high, high >= 1"
            )
        if self.input_buffer < MAX_TCP_ADU:
            raise ValueError(f"input_buffer={self.input_buffer}: expected >= {MAX_TCP_ADU}")

    @property
    def bytes_per_connection(self) -> int:
        """Upper bound of the request and reply bytes one connection holds in the server."""
        return self.input_buffer + self.write_high_water + _FLUSH_BYTES + MAX_TCP_ADU


def _plausible_header_at(buf: bytearray, pos: int, end: int) -> int:
    """First offset >= pos where a plausible MBAP header begins (protocol id 0, length 2..254),
    else the first offset from which a header could still begin once more bytes arrive."""
    p = pos
    while True:
        i = buf.find(b"\x00\x00", p + 2, end)  # a protocol id of 0 at i: a header at i - 2
        if i < 0:
            return max(p, end - 5)  # a header may begin in the last bytes
        cand = i - 2
        if i + 4 > end:
            return cand  # its length has not arrived yet
        length = buf[i + 2] << 8 | buf[i + 3]
        if 2 <= length <= MAX_TCP_LENGTH:
            return cand
        p = cand + 1


class _TcpConnections:
    """The server's live TCP connections, its limits and its connection counters."""

    def __init__(self, handler: PduHandler, limits: TcpLimits, stats: ServerStats) -> None:
        self.handler = handler
        self.limits = limits
        self.stats = stats
        self.live: set[_TcpConnection] = set()
        self._refused_logged_at = -1e9

    def refused(self, peer: object) -> None:
        self.stats.refused += 1
        now = time.monotonic()
        if now - self._refused_logged_at >= 10.0:  # a connection flood is one line per 10 s
            self._refused_logged_at = now
            logger.warning(
                "Modbus TCP: refused a connection from %s: %d connection(s) already served "
                "(max_connections); %d refused so far",
                peer,
                len(self.live),
                self.stats.refused,
            )

    def buffered(self) -> int:
        total = 0
        for conn in self.live:
            total += conn.end - conn.start
            if conn.transport is not None:
                total += conn.transport.get_write_buffer_size()
        return total

    def close_all(self) -> None:
        for conn in list(self.live):
            conn.abort()


class _TcpConnection(asyncio.BufferedProtocol):
    """One Modbus TCP connection: every complete frame of the buffer is answered, in order.

    The socket is read into a fixed buffer of ``limits.input_buffer`` bytes. A header that is
    not Modbus TCP (protocol id other than 0, a length outside 2..254) is a framing error: the
    bytes from it are skipped up to the next offset where a plausible header begins, and
    serving goes on from there (nothing is answered for the skipped bytes). When the replies the
    client has not read exceed ``write_high_water``, the connection is not read (the requests
    stay in the kernel's socket buffer) until they drain below ``write_low_water``.
    """

    def __init__(self, conns: _TcpConnections) -> None:
        self.conns = conns
        self.handler = conns.handler
        limits = conns.limits
        self.idle_s = limits.idle_timeout_s
        self.buf = bytearray(limits.input_buffer)
        self.view = memoryview(self.buf)
        self.start = 0  # first byte not yet served
        self.end = 0  # end of the bytes received
        self.paused = False  # the transport's write buffer is above the high-water mark
        self.accepted = False
        self.closing = False
        self.last_request = time.monotonic()
        self.transport: asyncio.Transport | None = None
        self._idle_timer: asyncio.TimerHandle | None = None

    # -- asyncio callbacks ---------------------------------------------------------------------
    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]
        conns = self.conns
        if len(conns.live) >= conns.limits.max_connections:
            conns.refused(transport.get_extra_info("peername"))
            transport.abort()  # type: ignore[attr-defined]
            return
        self.accepted = True
        conns.live.add(self)
        conns.stats.connections += 1
        limits = conns.limits
        self.transport.set_write_buffer_limits(limits.write_high_water, limits.write_low_water)
        if self.idle_s > 0:
            loop = asyncio.get_running_loop()
            self._idle_timer = loop.call_later(self.idle_s, self._idle_check)

    def connection_lost(self, exc: Exception | None) -> None:
        if self._idle_timer is not None:
            self._idle_timer.cancel()
            self._idle_timer = None
        if self.accepted:
            self.conns.live.discard(self)
        self.closing = True
        self.transport = None

    def get_buffer(self, sizehint: int) -> memoryview:
        # never empty: after serving, fewer than MAX_TCP_ADU bytes wait, at the buffer's start,
        # unless the connection is paused, and a paused connection is not read
        return self.view[self.end :]

    def buffer_updated(self, nbytes: int) -> None:
        self.end += nbytes
        self._serve()

    def eof_received(self) -> bool:
        return False  # close; replies already written are still sent

    def pause_writing(self) -> None:
        self.paused = True
        self.conns.stats.paused += 1
        if self.transport is not None and not self.closing:
            self.transport.pause_reading()

    def resume_writing(self) -> None:
        self.paused = False
        if self.transport is None or self.closing:
            return
        self._serve()  # what was buffered meanwhile
        if not self.paused and self.transport is not None and not self.closing:
            self.transport.resume_reading()

    # -- serving -------------------------------------------------------------------------------
    def _serve(self) -> None:
        buf, pos, end = self.buf, self.start, self.end
        view = self.view
        handle = self.handler.handle
        out: list[bytes] = []
        pending = 0
        served = 0
        while end - pos >= 7 and not self.paused:
            tid, proto, length, unit = _MBAP.unpack_from(buf, pos)
            if proto != 0 or not 2 <= length <= MAX_TCP_LENGTH:
                self.conns.stats.framing_errors += 1
                skip = _plausible_header_at(buf, pos + 1, end)
                logger.debug("Modbus TCP: framing error, %d byte(s) skipped", skip - pos)
                pos = skip
                continue
            fend = pos + 6 + length
            if fend > end:
                break
            resp = handle(bytes(view[pos + 7 : fend]))
            out.append(_MBAP.pack(tid, 0, len(resp) + 1, unit) + resp)
            pending += len(resp) + 7
            served += 1
            pos = fend
            if pending >= _FLUSH_BYTES:
                self._write(out)  # may pause (pause_writing runs inside write)
                out, pending = [], 0
        if out:
            self._write(out)
        if served:
            self.last_request = time.monotonic()
        # keep what is not served at the buffer's start
        if pos >= end:
            self.start = self.end = 0
        elif pos > 0:
            n = end - pos
            buf[:n] = bytes(view[pos:end])
            self.start, self.end = 0, n
        else:
            self.start = pos
        if self.end == len(buf) and not self.paused:
            # cannot happen (a maximal ADU fits; framing errors skip): never read into nothing
            logger.error("Modbus TCP: input buffer full without a frame; closing the connection")
            self.abort()

    def _write(self, out: list[bytes]) -> None:
        if self.transport is not None and not self.closing:
            self.transport.write(out[0] if len(out) == 1 else b"".join(out))

    def _idle_check(self) -> None:
        self._idle_timer = None
        if self.transport is None or self.closing:
            return
        idle = time.monotonic() - self.last_request
        if idle >= self.idle_s:
            self.conns.stats.idle_closed += 1
            logger.info(
                "Modbus TCP: closing %s: no request for %.1f s (idle_timeout_s)",
                self.transport.get_extra_info("peername"),
                idle,
            )
            self.abort()
            return
        loop = asyncio.get_running_loop()
        self._idle_timer = loop.call_later(self.idle_s - idle, self._idle_check)

    def abort(self) -> None:
        """Close at once, dropping replies the client has not read."""
        self.closing = True
        if self.transport is not None:
            self.transport.abort()


# Modbus RTU ADU: address, at most 253 PDU bytes, CRC (Modbus over serial line v1.02, 2.5.1.1)
MAX_RTU_ADU = 256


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
    addressed to us, gets exception 1. A bad CRC, or more than 256 bytes (the longest RTU frame)
    without a frame, is a framing error: what is buffered and whatever follows without a silence
    of 3.5 characters is dropped (the standard's resync: a frame starts after a silence). Only
    ``device_id`` is answered; id 0 is a broadcast: applied, never answered.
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
        discarding = False  # after a framing error: drop everything up to the line's silence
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
            if chunk and discarding and now - last_rx <= self.silence_s:
                last_rx = now  # still the bad frame: no silence yet
                continue
            discarding = False
            if chunk:
                if buf and now - last_rx > self.silence_s * 4:
                    buf = b""  # a stale fragment of an earlier frame
                buf += chunk
                last_rx = now
                if len(buf) > MAX_RTU_ADU and _rtu_request_size(buf) in (None, 0):
                    # longer than any Modbus RTU frame and still no frame: a framing error
                    self.handler.stats.framing_errors += 1
                    logger.debug("Modbus RTU: %d bytes without a frame, dropped", len(buf))
                    buf = b""
                    discarding = True
                    continue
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
                    self.handler.stats.framing_errors += 1
                    buf = b""
                    discarding = True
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
    limits
        TCP connection limit, idle timeout, back-pressure and buffer sizes (``TcpLimits``;
        its defaults when None).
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
        limits: TcpLimits | None = None,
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
        self.limits = limits if limits is not None else TcpLimits()
        self.tcp_handler = PduHandler(rt)
        self.rtu_handler = PduHandler(rt)
        self._conns = _TcpConnections(self.tcp_handler, self.limits, self.tcp_handler.stats)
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
        """Requests, exceptions and framing errors over both transports; TCP connections."""
        a, b = self.tcp_handler.stats, self.rtu_handler.stats
        return ServerStats(
            requests=a.requests + b.requests,
            exceptions=a.exceptions + b.exceptions,
            errors=a.errors + b.errors,
            refused_writes=a.refused_writes + b.refused_writes,
            framing_errors=a.framing_errors + b.framing_errors,
            connections=a.connections,
            refused=a.refused,
            idle_closed=a.idle_closed,
            paused=a.paused,
        )

    @property
    def open_connections(self) -> int:
        """TCP connections being served now."""
        return len(self._conns.live)

    def buffered_bytes(self, timeout_s: float = 5.0) -> int:
        """Bytes the server holds for its TCP connections now: requests received and not yet
        served, and replies the transports have not handed to the kernel (measured in the
        server's thread)."""
        loop = self._loop
        if loop is None or loop.is_closed():
            return 0
        fut: concurrent.futures.Future[int] = concurrent.futures.Future()
        loop.call_soon_threadsafe(lambda: fut.set_result(self._conns.buffered()))
        return fut.result(timeout_s)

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
                conns = self._conns
                self._tcp = await self._loop.create_server(
                    lambda: _TcpConnection(conns), self.host, self.port, reuse_address=True
                )
                bound = self._tcp.sockets[0].getsockname()
                self.tcp_address = (str(bound[0]), int(bound[1]))
                lim = self.limits
                logger.info(
                    "Modbus TCP serving on %s:%d (max %d connections, idle timeout %s, "
                    "back-pressure above %d bytes of unread replies)",
                    *self.tcp_address,
                    lim.max_connections,
                    f"{lim.idle_timeout_s:g} s" if lim.idle_timeout_s > 0 else "off",
                    lim.write_high_water,
                )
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
            self._conns.close_all()
            with suppress(Exception):
                await asyncio.wait_for(self._tcp.wait_closed(), 2.0)
            self._tcp = None
        if self._rtu is not None:
            self._rtu.stop(5.0)
            self._rtu = None
