"""Soft PLC benchmark: scan time of the reference program against hand-written Python, the
Modbus FC16 round trip against ``softplc serve``, and the Modbus server's CPU per request while
the PLC application scans every millisecond.

Run alone with ``.venv/bin/python -m bench.bench_softplc``; ``make bench`` calls ``main()``.
"""

from __future__ import annotations

import logging
import os
import socket
import statistics
import struct
import subprocess
import sys
import time
from pathlib import Path

from testkit.ports import free_port

logger = logging.getLogger(__name__)

REFERENCE = Path(__file__).parent / "reference" / "three_lists.st"
LIST_LEN = 64
CYCLE_US = 10_000
SCANS = 1000
REPEATS = 15
MODBUS_ROUND_TRIPS = 300
MAILBOX_WORDS = 122
MAILBOX_HOLDING = 1024  # %MW0 in OpenPLC's map

COMMAND = ".venv/bin/python -m bench.bench_softplc"


# -- the reference logic written by hand in plain Python ---------------------------------------


class Target:
    """One element of a target list (the ST struct ST_Target)."""

    __slots__ = ("id", "fire_us", "off_us", "lane", "state")

    def __init__(self) -> None:
        self.id = 0
        self.fire_us = 0
        self.off_us = 0
        self.lane = 0
        self.state = 0


def scan_list(
    targets: list[Target], now_us: int, pulse_us: int, period_us: int, fired: int
) -> tuple[int, int, int, int]:
    """FB_ScanList by hand: returns (pending, firing, fired, lanes)."""
    pending = firing = lanes = 0
    for t in targets:
        state = t.state
        if state == 1:
            if t.fire_us <= now_us:
                t.state = 2
                t.off_us = t.fire_us + pulse_us
                fired += 1
                firing += 1
                lanes |= 1 << t.lane
            else:
                pending += 1
        elif state == 2:
            if t.off_us <= now_us:
                t.state = 1
                t.fire_us += period_us
                pending += 1
            else:
                firing += 1
                lanes |= 1 << t.lane
    return pending, firing, fired, lanes


class HandWritten:
    """The program ``main`` of three_lists.st by hand."""

    def __init__(self) -> None:
        self.front = [Target() for _ in range(LIST_LEN)]
        self.rear = [Target() for _ in range(LIST_LEN)]
        self.spray = [Target() for _ in range(LIST_LEN)]
        self.fired = [0, 0, 0]
        self.initialised = False
        self.pending = self.firing = self.total_fired = 0

    def scan(self, now_us: int) -> None:
        if not self.initialised:
            for i in range(LIST_LEN):
                for lst, idx, dt in (
                    (self.front, i, 0),
                    (self.rear, i + 64, 5000),
                    (self.spray, i + 128, 2500),
                ):
                    t = lst[i]
                    t.id = idx
                    t.fire_us = now_us + i * 10_000 + dt
                    t.lane = i % 9
                    t.state = 1
            self.initialised = True
        p1, f1, self.fired[0], _ = scan_list(self.front, now_us, 40_000, 640_000, self.fired[0])
        p2, f2, self.fired[1], _ = scan_list(self.rear, now_us, 40_000, 640_000, self.fired[1])
        p3, f3, self.fired[2], _ = scan_list(self.spray, now_us, 30_000, 640_000, self.fired[2])
        self.pending = p1 + p2 + p3
        self.firing = f1 + f2 + f3
        self.total_fired = sum(self.fired)


# -- measurements --------------------------------------------------------------------------------


def _time_softplc(scans: int) -> tuple[float, float, object]:
    """(wall us/scan, CPU us/scan, runtime) of ``scans`` virtual-clock scans."""
    from plc.runtime import load

    rt = load([REFERENCE], clock="virtual")
    rt.scan(1)  # initialisation scan, not timed
    c0, t0 = time.process_time(), time.perf_counter()
    rt.scan(scans)
    t1, c1 = time.perf_counter(), time.process_time()
    return (t1 - t0) / scans * 1e6, (c1 - c0) / scans * 1e6, rt


def _time_python(scans: int) -> tuple[float, float, HandWritten]:
    """(wall us/scan, CPU us/scan, state) of the hand-written logic over the same scans."""
    hw = HandWritten()
    hw.scan(0)
    now = 0
    c0, t0 = time.process_time(), time.perf_counter()
    for _ in range(scans):
        now += CYCLE_US
        hw.scan(now)
    t1, c1 = time.perf_counter(), time.process_time()
    return (t1 - t0) / scans * 1e6, (c1 - c0) / scans * 1e6, hw


def _modbus_round_trip() -> tuple[float, float, bool]:
    from pymodbus.client import ModbusTcpClient

    port = free_port()
    root = Path(__file__).resolve().parent.parent
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "plc.runtime",
            "serve",
            str(REFERENCE),
            "--modbus",
            f"127.0.0.1:{port}",
            "--cycle",
            "10ms",
        ],
        cwd=root,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 30
        while True:  # poll with a plain socket: no client error logs while serve starts
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("softplc serve did not come up") from None
                time.sleep(0.05)
        client = ModbusTcpClient("127.0.0.1", port=port, timeout=2)
        if not client.connect():
            raise RuntimeError(f"cannot connect to softplc serve on port {port}")
        samples = []
        for k in range(MODBUS_ROUND_TRIPS):
            values = [(k + j) & 0xFFFF for j in range(MAILBOX_WORDS)]
            t0 = time.perf_counter()
            rr = client.write_registers(MAILBOX_HOLDING, values)
            samples.append((time.perf_counter() - t0) * 1e6)
            if rr.isError():
                raise RuntimeError(f"FC16 answered {rr}")
        back = client.read_holding_registers(MAILBOX_HOLDING, count=MAILBOX_WORDS)
        landed = (not back.isError()) and back.registers == values
        client.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    samples.sort()
    return statistics.median(samples), samples[int(0.95 * (len(samples) - 1))], landed


SERVER_REQUESTS = 3000


def _server_cpu_per_request() -> tuple[float, float, float]:
    """CPU of the soft PLC process per FC 23 request (the gateway's batch write + result read:
    24 registers written, 14 read), over a raw socket: (CPU us per request above the idle rate,
    round trip median us, p99 us). The process runs the real application on the wall clock
    (1 ms task, ``testkit.softplc``); the write goes to a word it does not use."""
    from testkit.softplc import SoftPlcProcess

    with SoftPlcProcess(auto_inputs=False) as plc:
        pid = plc.proc.pid

        def ticks() -> int:
            with open(f"/proc/{pid}/stat") as fh:
                f = fh.read().rsplit(")", 1)[1].split()
            return int(f[11]) + int(f[12])

        hz = os.sysconf("SC_CLK_TCK")
        t0, w0 = ticks(), time.monotonic()
        time.sleep(3.0)
        idle_per_s = (ticks() - t0) / (time.monotonic() - w0)
        pdu = struct.pack(">BHHHHB", 23, 1024 + 900, 14, 1024 + 1000, 24, 48) + bytes(48)
        rtts = []
        with socket.create_connection(("127.0.0.1", plc.port), timeout=5) as sock:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            t0, w0 = ticks(), time.monotonic()
            for i in range(SERVER_REQUESTS):
                a = time.perf_counter()
                sock.sendall(struct.pack(">HHHB", i & 0xFFFF, 0, len(pdu) + 1, 1) + pdu)
                got = b""
                while len(got) < 7 or len(got) < 6 + struct.unpack(">H", got[4:6])[0]:
                    chunk = sock.recv(512)
                    if not chunk:
                        raise RuntimeError("connection closed by the soft PLC")
                    got += chunk
                rtts.append((time.perf_counter() - a) * 1e6)
                if got[7] != 23:
                    raise RuntimeError(f"FC 23 answered with an exception: {got[7:].hex()}")
            busy = (ticks() - t0) - idle_per_s * (time.monotonic() - w0)
    rtts.sort()
    return busy / hz * 1e6 / SERVER_REQUESTS, statistics.median(rtts), rtts[int(0.99 * len(rtts))]


def main() -> list[dict]:
    """Measure and return the figures (see bench/__main__.py)."""
    # Interleaved repetitions, best of each: both see the same load on a shared machine. The
    # order alternates so that neither always runs right after the other. CPU time
    # (process_time) is reported too: other processes on the machine do not count in it.
    st_runs: list[tuple[float, float]] = []
    py_runs: list[tuple[float, float]] = []
    for k in range(REPEATS):
        if k % 2:
            py_runs.append(_time_python(SCANS)[:2])
            st_runs.append(_time_softplc(SCANS)[:2])
        else:
            st_runs.append(_time_softplc(SCANS)[:2])
            py_runs.append(_time_python(SCANS)[:2])
    st_us, py_us = min(r[0] for r in st_runs), min(r[0] for r in py_runs)
    st_cpu, py_cpu = min(r[1] for r in st_runs), min(r[1] for r in py_runs)
    ratios_cpu = sorted(s[1] / p[1] for s, p in zip(st_runs, py_runs, strict=True))
    # Same logic, same results: compare the state after the same number of scans.
    _, _, rt = _time_softplc(SCANS)
    _, _, hw = _time_python(SCANS)
    same = rt.get("main.fired") == hw.total_fired and rt.get("main.pending") == hw.pending  # type: ignore[attr-defined]
    figures = [
        {
            "name": "softplc scan, reference program (3 x 64 targets)",
            "value": round(st_us, 2),
            "unit": "us/scan",
            "command": COMMAND,
            "note": f"best of {REPEATS} runs (interleaved with the Python ones) of {SCANS} "
            f"virtual-clock scans of bench/reference/three_lists.st; CPU time {st_cpu:.2f} us",
        },
        {
            "name": "same logic hand-written in plain Python",
            "value": round(py_us, 2),
            "unit": "us/scan",
            "command": COMMAND,
            "note": f"bench_softplc.HandWritten, same run; CPU time {py_cpu:.2f} us; results "
            f"equal to the ST run: {same}",
        },
        {
            "name": "softplc / hand-written Python scan time ratio",
            "value": round(st_us / py_us, 2),
            "unit": "x",
            "command": COMMAND,
            "note": "wall time, best of each; aim: within 2x",
        },
        {
            "name": "softplc / hand-written Python CPU time ratio",
            "value": round(st_cpu / py_cpu, 2),
            "unit": "x",
            "command": COMMAND,
            "note": f"process_time, best of each; per-pair ratios {ratios_cpu[0]:.2f}.."
            f"{ratios_cpu[-1]:.2f} (median {statistics.median(ratios_cpu):.2f}); aim: within 2x",
        },
    ]
    try:
        med, p95, landed = _modbus_round_trip()
        figures.append(
            {
                "name": "Modbus TCP FC16 of 122 registers, round trip against softplc serve",
                "value": round(med, 1),
                "unit": "us (median)",
                "command": COMMAND,
                "note": f"{MODBUS_ROUND_TRIPS} writes on loopback, p95 {p95:.1f} us, 10 ms cycle; last write read back equal: {landed}",
            }
        )
    except (RuntimeError, OSError) as exc:
        logger.error("Modbus round trip not measured: %s", exc)
        figures.append(
            {
                "name": "Modbus TCP FC16 of 122 registers, round trip against softplc serve",
                "value": None,
                "unit": "us (median)",
                "command": COMMAND,
                "note": f"not measured: {exc}",
            }
        )
    try:
        cpu, rtt50, rtt99 = _server_cpu_per_request()
        figures += [
            {"name": "soft PLC Modbus server CPU per FC23 request", "value": round(cpu, 1),
             "unit": "us", "command": COMMAND,
             "note": f"{SERVER_REQUESTS} requests (write 24 + read 14 registers), PLC application "
             "on a 1 ms wall-clock task; process CPU above its idle rate"},
            {"name": "FC23 round trip against the scanning application", "value": round(rtt50, 1),
             "unit": "us (median)", "command": COMMAND, "note": f"p99 {rtt99:.0f} us"},
        ]  # fmt: skip
    except (RuntimeError, OSError, ValueError) as exc:
        logger.error("server CPU not measured: %s", exc)
    return figures


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO)
    for fig in main():
        sys.stdout.write(f"{fig['name']}: {fig['value']} {fig['unit']}  ({fig['note']})\n")
