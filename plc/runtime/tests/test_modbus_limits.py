"""The Modbus TCP server's limits: back-pressure against a client that never reads, the
connection limit, the idle timeout, framing errors and their resync, and the RSS of a real
``softplc serve`` under a client that never reads."""

from __future__ import annotations

import dataclasses
import select
import socket
import struct
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from plc.runtime import load
from plc.runtime.cli import _TcpLimitDefaults
from plc.runtime.modbus_server import MAX_TCP_ADU, ModbusServer, TcpLimits
from plc.runtime.tests import flood

PROGRAM = """
PROGRAM main
VAR
    mem AT %MW0 : ARRAY[0..124] OF WORD;   (* holding 1024 .. 1148 *)
    out AT %QW0 : WORD;
    scans : DINT;
END_VAR
scans := scans + 1;
out := mem[0];
END_PROGRAM
"""

READ_125 = struct.pack(">BHH", 3, 1024, 125)  # the longest reply: 259 bytes for 12 sent


def _frame(tid: int, pdu: bytes) -> bytes:
    return struct.pack(">HHHB", tid, 0, len(pdu) + 1, 1) + pdu


def _answer(sock: socket.socket) -> bytes:
    """One whole response ADU (header and PDU); b"" when the server closed the connection."""
    data = b""
    need = 7
    while len(data) < need:
        try:
            chunk = sock.recv(need - len(data))
        except ConnectionResetError:
            return b""
        if not chunk:
            return b""
        data += chunk
        if len(data) >= 7:
            need = 6 + struct.unpack(">H", data[4:6])[0]
    return data


def _round_trip(addr: tuple[str, int], tid: int = 1) -> bytes:
    with socket.create_connection(addr, timeout=5) as s:
        s.sendall(_frame(tid, struct.pack(">BHH", 3, 1024, 2)))
        return _answer(s)


@pytest.fixture
def rt(write_st):
    return load([write_st("p.st", PROGRAM)], clock="virtual")


@pytest.fixture
def scanning(rt) -> Iterator[None]:
    stop = threading.Event()

    def scanner() -> None:
        while not stop.wait(0.001):
            rt.scan(1)

    th = threading.Thread(target=scanner, daemon=True)
    th.start()
    yield
    stop.set()
    th.join(10)


def test_cli_defaults_are_the_servers() -> None:
    d = TcpLimits()
    assert (
        d.max_connections,
        d.idle_timeout_s,
        d.write_high_water,
        d.write_low_water,
        d.input_buffer,
    ) == (
        _TcpLimitDefaults.max_connections,
        _TcpLimitDefaults.idle_timeout_s,
        _TcpLimitDefaults.write_high_water,
        _TcpLimitDefaults.write_low_water,
        _TcpLimitDefaults.input_buffer,
    )


@pytest.mark.parametrize(
    "bad",
    [
        {"max_connections": 0},
        {"idle_timeout_s": -1.0},
        {"idle_timeout_s": float("nan")},
        {"write_high_water": 0, "write_low_water": 0},
        {"write_high_water": 1000, "write_low_water": 2000},
        {"input_buffer": MAX_TCP_ADU - 1},
    ],
)
def test_bad_limits_are_refused(bad: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        dataclasses.replace(TcpLimits(), **bad)


def test_client_that_never_reads_is_bounded_and_others_are_served(rt, scanning) -> None:
    """A client pipelines the longest reads and never reads a reply: the server stops reading
    it once its unread replies pass the high-water mark; what it holds for that connection
    stays below ``TcpLimits.bytes_per_connection``; another client is served meanwhile."""
    limits = TcpLimits(write_high_water=16 * 1024, write_low_water=4 * 1024, idle_timeout_s=0)
    with ModbusServer(rt, port=0, limits=limits) as server:
        assert server.tcp_address is not None
        hog = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        hog.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # fill up soon
        hog.connect(server.tcp_address)
        hog.setblocking(False)
        burst = b"".join(_frame(k & 0xFFFF, READ_125) for k in range(512))  # 6 KiB
        sent = 0
        peak = 0
        deadline = time.monotonic() + 30
        # send until the hog's requests no longer go out (the server does not read them)
        # and the server has paused the connection
        while time.monotonic() < deadline:
            try:
                sent += hog.send(burst)
                continue
            except BlockingIOError:
                pass
            peak = max(peak, server.buffered_bytes())
            if server.stats.paused >= 1:
                _, writable, _ = select.select([], [hog], [], 0.2)
                if not writable:
                    break
        else:
            pytest.fail("the server kept reading a client that never reads")
        for _ in range(20):  # the server holds still: no more than the bound
            peak = max(peak, server.buffered_bytes())
        assert peak <= limits.bytes_per_connection, (peak, limits.bytes_per_connection)
        assert server.stats.paused >= 1
        assert sent > 10 * limits.bytes_per_connection  # it really sent a flood
        # another client is served while the hog is paused
        with socket.create_connection(server.tcp_address, timeout=5) as other:
            other.sendall(_frame(1, struct.pack(">BHH", 3, 1024, 2)))
            assert _answer(other)[7:9] == bytes([3, 4])
            assert server.open_connections == 2  # the hog is still connected, only paused
        hog.close()


def test_connection_limit(rt) -> None:
    limits = TcpLimits(max_connections=2, idle_timeout_s=0)
    with ModbusServer(rt, port=0, limits=limits) as server:
        addr = server.tcp_address
        assert addr is not None
        a = socket.create_connection(addr, timeout=5)
        b = socket.create_connection(addr, timeout=5)
        try:
            for s in (a, b):
                s.sendall(_frame(1, READ_125))
                assert _answer(s)[7] == 3
            # the third is accepted by the kernel and closed by the server at once
            with socket.create_connection(addr, timeout=5) as c:
                c.sendall(_frame(2, READ_125))
                assert _answer(c) == b""
            assert server.stats.refused == 1
            a.close()
            deadline = time.monotonic() + 10
            while server.open_connections > 1:  # the server sees the close
                assert time.monotonic() < deadline
                time.sleep(0.005)
            assert _round_trip(addr)[7] == 3  # a place is free again
            b.sendall(_frame(3, READ_125))
            assert _answer(b)[7] == 3
        finally:
            a.close()
            b.close()


def test_idle_timeout(rt) -> None:
    limits = TcpLimits(idle_timeout_s=0.3)
    with ModbusServer(rt, port=0, limits=limits) as server:
        addr = server.tcp_address
        assert addr is not None
        with (
            socket.create_connection(addr, timeout=10) as busy,
            socket.create_connection(addr, timeout=10) as idle,
        ):
            idle.sendall(_frame(1, READ_125))
            assert _answer(idle)[7] == 3
            t0 = time.monotonic()
            # `busy` sends a request every 50 ms while `idle` sends none: only `idle` is closed
            idle.setblocking(False)
            closed_after = None
            tid = 1
            while closed_after is None:
                assert time.monotonic() - t0 < 10, "idle connection not closed"
                busy.sendall(_frame(tid, READ_125))
                assert _answer(busy)[7] == 3
                tid += 1
                readable, _, _ = select.select([idle], [], [], 0.05)
                if readable:
                    try:
                        data = idle.recv(64)
                    except ConnectionResetError:
                        data = b""
                    assert data == b""
                    closed_after = time.monotonic() - t0
            assert closed_after >= 0.3 - 0.01
            assert server.stats.idle_closed == 1
            busy.sendall(_frame(tid, READ_125))
            assert _answer(busy)[7] == 3  # still served after more than the timeout


@pytest.mark.parametrize(
    "bad",
    [
        pytest.param(b"\xff" * 37, id="garbage"),
        pytest.param(struct.pack(">HHHB", 5, 1, 6, 1) + b"\x03\x00\x00\x00\x01", id="protocol-id"),
        pytest.param(struct.pack(">HHHB", 5, 0, 1, 1), id="length-1"),
        # longer than the longest ADU (260 bytes): a framing error, not a request
        pytest.param(
            struct.pack(">HHHBBHHB", 5, 0, 300, 1, 16, 1024, 146, 255) + b"\xaa" * 293,
            id="over-long",
        ),
        pytest.param(b"\xff" * 100_000, id="100k-garbage"),
    ],
)
def test_bad_frame_then_valid_frame_in_the_same_send(rt, bad: bytes) -> None:
    """The bytes of a bad frame are skipped up to the next plausible header: the valid frame
    right behind it (in the same segment) is answered, and nothing else is."""
    with ModbusServer(rt, port=0) as server:
        assert server.tcp_address is not None
        with socket.create_connection(server.tcp_address, timeout=5) as s:
            s.sendall(bad + _frame(42, struct.pack(">BHH", 3, 1024, 2)))
            resp = _answer(s)
            assert resp[:2] == struct.pack(">H", 42) and resp[7:9] == bytes([3, 4])
            s.sendall(_frame(43, struct.pack(">BHH", 3, 1024, 1)))
            assert _answer(s)[:2] == struct.pack(">H", 43)
        assert server.stats.framing_errors >= 1
        assert server.buffered_bytes() == 0


def test_frame_split_across_sends_is_served(rt) -> None:
    with ModbusServer(rt, port=0) as server:
        assert server.tcp_address is not None
        frame = _frame(9, struct.pack(">BHHB", 16, 1024, 2, 4) + b"\x00\x07\x00\x08")
        with socket.create_connection(server.tcp_address, timeout=5) as s:
            for k in range(len(frame)):
                s.sendall(frame[k : k + 1])
                time.sleep(0.001)  # separate segments (pacing, not synchronisation)
            assert _answer(s)[7] == 16
        rt.scan(1)
        assert rt.get("main.mem[1]") == 8


@pytest.mark.process
def test_serve_rss_is_bounded_under_a_client_that_never_reads(tmp_path: Path) -> None:
    """``softplc serve`` in a subprocess, one client pipelining reads and never reading for 3 s
    (the server before back-pressure grew by about 100 MiB in 3 s): the server's RSS grows by
    less than 8 MiB (the stated bound: bytes_per_connection, about 70 KiB with the defaults,
    plus the interpreter's own growth)."""
    src = tmp_path / "p.st"
    src.write_text(PROGRAM, encoding="utf-8")
    result = flood.run([str(src)], seconds=3.0, python=sys.executable)
    assert result["sent_bytes"] > 1_000_000, result  # it did flood
    assert result["rss_growth_kib"] < 8 * 1024, result
    assert result["other_client_ok"], result


@pytest.mark.parametrize(
    "option",
    [
        ["--max-connections", "0"],
        ["--idle-timeout", "-1"],
        ["--write-high-water", "100", "--write-low-water", "200"],
        ["--input-buffer", "100"],
    ],
)
def test_serve_refuses_bad_limits(write_st, option: list[str]) -> None:
    from plc.runtime.cli import EXIT_USAGE, main

    src = write_st("p.st", PROGRAM)
    assert main(["serve", str(src), "--modbus", "127.0.0.1:0", *option]) == EXIT_USAGE
