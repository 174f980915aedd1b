"""``python -m gateway.softplc_harness``: the real soft PLC running the real PLC application, in a
process of its own, for the gateway's and clocksync's tests and benchmarks.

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

from plclink.config import DEFAULT_ST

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


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m gateway.softplc_harness", description=__doc__.splitlines()[0]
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

    paths = a.st or [str(x) for x in DEFAULT_ST]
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
