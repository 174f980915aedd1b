"""``python -m testkit.softplc``: the real soft PLC running the real PLC application, in a
process of its own, for the gateway's and clocksync's tests and benchmarks;
:class:`SoftPlcProcess` starts it as a child process and talks to it.

It loads the program (plc/st_src/app + platform/softplc), serves Modbus TCP on 127.0.0.1 (a free
port) and/or RTU on a device, scans on the wall clock, and tells its parent the truth about the
PLC clock: Linux's CLOCK_MONOTONIC is one clock for every process, so pairs of
(``time.monotonic_ns()``, ``rt.plc_clock_us()``) sampled here hold for the parent too.

Protocol: one JSON line on stdout when serving (``{"event": "ready", "port": P, "truth": ...}``),
then one command per stdin line: ``truth`` (new truth pairs), ``force NAME VALUE``, ``dump NAME``
(value of a variable), ``stats``, ``quit``. End of stdin also stops it, so a crashed test never
leaves it behind. A PLC restart is modelled the hard way: kill this process and start another on
the same port (memory zero, the clock starts again at its offset).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import threading
import time
from typing import Any

from plc.sources import softplc_program

logger = logging.getLogger(__name__)

AUTO_INPUTS = {"EStopOk": True, "MachineEnable": True, "MachineStopped": False}
"""Inputs forced so that the application may enter AUTO (E-stop chain closed, machine enabled)."""


def truth_pairs(rt: Any, n: int = 5) -> list[list[int]]:
    """(PC monotonic ns, PLC clock us) pairs, each from the tightest of 20 back-to-back samples."""
    out = []
    for _ in range(n):
        best: tuple[int, int, int] | None = None
        for _ in range(20):
            t0 = time.monotonic_ns()
            plc = int(rt.plc_clock_us())
            t1 = time.monotonic_ns()
            if best is None or t1 - t0 < best[0]:
                best = (t1 - t0, (t0 + t1) // 2, plc)
        assert best is not None
        out.append([best[1], best[2]])
        time.sleep(0.01)
    return out


def _parse_value(text: str) -> Any:
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    return int(text)


class SoftPlcProcess:
    """The real soft PLC (``python -m testkit.softplc``) as a child process.

    ``truth`` holds (PC monotonic ns, PLC clock us) pairs; :meth:`true_plc_us` interpolates.
    The child stops by itself when this object is closed (its stdin ends).
    """

    def __init__(
        self,
        clock_offset_us: int = 0,
        clock_drift_ppm: float = 0.0,
        port: int = 0,
        rtu: str | None = None,
        auto_inputs: bool = True,
        tcp: bool = True,
    ) -> None:
        import subprocess
        import sys

        cmd = [sys.executable, "-m", "testkit.softplc"]
        if tcp:
            cmd += ["--tcp", "--port", str(port)]
        if rtu:
            cmd += ["--rtu", rtu]
        cmd += [
            "--clock-offset-us",
            str(clock_offset_us),
            "--clock-drift-ppm",
            str(clock_drift_ppm),
        ]
        if auto_inputs:
            cmd.append("--auto-inputs")
        self.cmd = cmd
        self.clock_offset_us = clock_offset_us
        self.clock_drift_ppm = clock_drift_ppm
        import tempfile

        self._stderr = tempfile.TemporaryFile(mode="w+")
        self.proc = subprocess.Popen(
            cmd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            text=True,
            bufsize=1,
        )
        ready = self._reply()
        if ready.get("event") != "ready":
            raise RuntimeError(f"soft PLC harness did not start: {ready}")
        self.port: int = ready["port"] or 0
        self.truth: list[list[int]] = ready["truth"]

    def _reply(self) -> dict:
        import json

        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            self.proc.wait(timeout=5)
            self._stderr.seek(0)
            tail = "".join(self._stderr.readlines()[-12:])
            raise RuntimeError(
                f"soft PLC harness exited (code {self.proc.poll()}): {' '.join(self.cmd)}\n{tail}"
            )
        return json.loads(line)

    def _ask(self, text: str) -> dict:
        assert self.proc.stdin is not None
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()
        return self._reply()

    def refresh_truth(self) -> None:
        self.truth = self.truth + self._ask("truth")["truth"]

    def true_plc_us(self, pc_ns: int) -> float:
        """The PLC clock at PC monotonic ``pc_ns``: the runtime's clock is exactly
        ``offset + (1 + drift) * (t - t_start)``; the pairs give ``t_start``."""
        import statistics

        k = 1.0 + self.clock_drift_ppm * 1e-6
        t_start = statistics.median(
            t - (p - self.clock_offset_us) / k * 1000.0 for t, p in self.truth
        )
        return self.clock_offset_us + k * (pc_ns - t_start) / 1000.0

    def force(self, name: str, value: object) -> None:
        self._ask(f"force {name} {str(value).lower()}")

    def get(self, name: str) -> object:
        return self._ask(f"dump {name}")["value"]

    def kill(self) -> None:
        """SIGKILL: the PLC dies without a goodbye."""
        self.proc.kill()
        self.proc.wait()

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                assert self.proc.stdin is not None
                self.proc.stdin.close()
                self.proc.wait(timeout=5)
            except (OSError, ValueError):
                pass
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        self._stderr.close()

    def __enter__(self) -> SoftPlcProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m testkit.softplc", description=__doc__.splitlines()[0]
    )
    p.add_argument("--st", action="append", help="PLC sources (default: app + platform/softplc)")
    p.add_argument("--tcp", action="store_true", help="serve Modbus TCP on a free 127.0.0.1 port")
    p.add_argument("--port", type=int, default=0, help="TCP port (default: a free one)")
    p.add_argument("--rtu", help="serve Modbus RTU on this device")
    p.add_argument("--device-id", type=int, default=1)
    p.add_argument("--clock-offset-us", type=int, default=0)
    p.add_argument("--clock-drift-ppm", type=float, default=0.0)
    p.add_argument("--auto-inputs", action="store_true", help=f"force {AUTO_INPUTS}")
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr)
    from plc.runtime import load
    from plc.runtime.modbus_server import ModbusServer

    paths = a.st or [str(x) for x in softplc_program()]
    rt = load(
        paths, clock="wall", clock_offset_us=a.clock_offset_us, clock_drift_ppm=a.clock_drift_ppm
    )
    if a.auto_inputs:
        for name, value in AUTO_INPUTS.items():
            rt.force(name, value)
    server = ModbusServer(
        rt,
        host="127.0.0.1",
        port=a.port if a.tcp or not a.rtu else None,
        rtu_device=a.rtu,
        device_id=a.device_id,
    )
    server.start()
    stop = threading.Event()
    scanner = threading.Thread(target=rt.run_wall, args=(stop,), name="scan", daemon=True)
    scanner.start()
    while rt.time_us < 1000:  # the wall clock is running
        time.sleep(0.001)
    port = server.tcp_address[1] if server.tcp_address else None

    def say(obj: dict[str, Any]) -> None:
        sys.stdout.write(json.dumps(obj) + "\n")
        sys.stdout.flush()

    say({"event": "ready", "port": port, "truth": truth_pairs(rt)})
    try:
        for line in sys.stdin:
            cmd = line.split()
            if not cmd:
                continue
            if cmd[0] == "quit":
                break
            if cmd[0] == "truth":
                say({"event": "truth", "truth": truth_pairs(rt)})
            elif cmd[0] == "force" and len(cmd) == 3:
                with rt.io_lock:
                    rt.force(cmd[1], _parse_value(cmd[2]))
                say({"event": "forced", "name": cmd[1]})
            elif cmd[0] == "dump" and len(cmd) == 2:
                with rt.io_lock:
                    say({"event": "value", "name": cmd[1], "value": rt.get(cmd[1])})
            elif cmd[0] == "stats":
                say({"event": "stats", "cycle": str(rt.cycle_stats), "state": rt.state})
            else:
                say({"event": "error", "error": f"unknown command {line.strip()!r}"})
    finally:
        stop.set()
        scanner.join(timeout=2)
        server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
