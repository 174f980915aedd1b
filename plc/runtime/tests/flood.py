"""A Modbus TCP client that sends and never reads, against ``softplc serve`` in a subprocess,
sampling the server's resident memory (Linux /proc).

    python -m plc.runtime.tests.flood FILES [--seconds 10] [--cwd DIR]

prints one JSON object: bytes sent, the server's RSS at the start and its maximum, and whether
another client was served at the end. ``--cwd`` runs the server from another checkout (the
figure's "before"). Used by test_modbus_limits and for docs/results.md.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import select
import socket
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from typing import Any

from testkit.ports import free_port

logger = logging.getLogger(__name__)

READ_125 = struct.pack(">BHH", 3, 1024, 125)  # 12 bytes sent, 259 bytes answered


def _frame(tid: int, pdu: bytes) -> bytes:
    return struct.pack(">HHHB", tid, 0, len(pdu) + 1, 1) + pdu


def rss_kib(pid: int) -> int:
    """Resident set size of process ``pid`` in KiB (VmRSS of /proc/PID/status)."""
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for pid {pid}")


def _wait_listening(port: int, proc: subprocess.Popen[bytes], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        if proc.poll() is not None:
            raise RuntimeError(f"softplc serve exited with {proc.returncode}")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1):
                return
        except OSError:
            if time.monotonic() > deadline:
                raise RuntimeError("softplc serve did not listen in time") from None
            time.sleep(0.05)


def _round_trip(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
            s.sendall(_frame(1, struct.pack(">BHH", 3, 1024, 1)))
            data = b""
            while len(data) < 11:
                chunk = s.recv(64)
                if not chunk:
                    return False
                data += chunk
            return data[7] == 3
    except OSError:
        return False


def run(
    files: Sequence[str],
    *,
    seconds: float = 10.0,
    python: str = sys.executable,
    cwd: str | None = None,
    sample_every_s: float = 0.25,
) -> dict[str, Any]:
    """Serve ``files``, flood for ``seconds`` with a client that never reads, return figures."""
    port = free_port()
    cmd = [python, "-m", "plc.runtime", "serve", *files, "--modbus", f"127.0.0.1:{port}"]
    cmd += ["--stats-every", "3600"]
    log = tempfile.TemporaryFile()  # the server's log, shown when it does not come up
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=log)
    try:
        try:
            _wait_listening(port, proc, 60.0)
        except RuntimeError as exc:
            log.seek(0)
            raise RuntimeError(f"{exc}: {log.read().decode(errors='replace')[-2000:]}") from None
        ok_before = _round_trip(port)
        rss0 = rss_kib(proc.pid)
        hog = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        hog.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        hog.connect(("127.0.0.1", port))
        hog.setblocking(False)
        burst = b"".join(_frame(k, READ_125) for k in range(512))
        sent = 0
        samples: list[tuple[float, int]] = [(0.0, rss0)]
        t0 = time.monotonic()
        next_sample = t0 + sample_every_s
        while (now := time.monotonic()) < t0 + seconds:
            if now >= next_sample:
                samples.append((round(now - t0, 2), rss_kib(proc.pid)))
                next_sample += sample_every_s
            try:
                sent += hog.send(burst)
            except BlockingIOError:
                select.select([], [hog], [], min(0.05, max(0.0, next_sample - now)))
        samples.append((round(time.monotonic() - t0, 2), rss_kib(proc.pid)))
        ok_after = _round_trip(port)
        hog.close()
        rss_max = max(kib for _, kib in samples)
        return {
            "seconds": seconds,
            "sent_bytes": sent,
            "rss_start_kib": rss0,
            "rss_max_kib": rss_max,
            "rss_growth_kib": rss_max - rss0,
            "other_client_ok": ok_before and ok_after,
            "samples": samples,
        }
    finally:
        proc.terminate()
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
        log.close()


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="flood", description=__doc__.splitlines()[0])
    p.add_argument("files", nargs="+")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--cwd", help="run the server from this directory (another checkout)")
    a = p.parse_args(argv)
    files = [os.path.abspath(f) for f in a.files]
    print(json.dumps(run(files, seconds=a.seconds, cwd=a.cwd)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
