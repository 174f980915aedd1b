"""``softplc``: the soft PLC's command line (also ``python -m plc.runtime``).

Commands (wherever FILES stands, a directory means every ``.st`` file below it)::

    softplc check FILES
    softplc run FILES --scans N [--cycle 10ms] [--dump out.json] [--watchdog 1s]
    softplc serve FILES [--modbus HOST:PORT] [--rtu DEVICE [--baud 115200] [--device-id 1]]
                        [--cycle 10ms] [--clock-offset-us N] [--clock-drift-ppm F] [--watchdog 1s]
                        [--max-connections 16] [--idle-timeout 60] [--write-high-water 65536]
                        [--write-low-water 16384] [--input-buffer 4096]
    softplc test DIRS [--junit out.xml] [--max-scans N]
    softplc export --target openplc|plcopen-xml|codesys|twincat [-o FILE] [--app DIR]
                   [--platform NAME|DIR]

Exit codes: 0 ok, 1 diagnostics, faults or test failures, 2 usage. Diagnostics are printed to
stderr as ``file:line:col: error: message``, every one, then a count.
"""

from __future__ import annotations

import argparse
import json
import logging
import re
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

logger = logging.getLogger(__name__)

EXIT_OK = 0
EXIT_FAIL = 1
EXIT_USAGE = 2

DEFAULT_MODBUS = "127.0.0.1:5020"
DEFAULT_STATS_EVERY_S = 10.0

_DURATION = re.compile(r"^\s*(?:t(?:ime)?#)?\s*([0-9]+(?:\.[0-9]+)?)\s*(us|ms|s|m|h)?\s*$", re.I)
_UNIT_US = {"us": 1, "ms": 1_000, "s": 1_000_000, "m": 60_000_000, "h": 3_600_000_000}


class UsageError(Exception):
    """A bad command line argument (exit code 2)."""


def parse_duration_us(text: str) -> int:
    """``10ms``, ``2.5ms``, ``500us``, ``1s``, ``T#10ms``; a bare number is milliseconds."""
    m = _DURATION.match(text)
    if not m:
        raise UsageError(f"bad duration {text!r}: expected e.g. 10ms, 500us, 1s or T#10ms")
    us = round(float(m.group(1)) * _UNIT_US[(m.group(2) or "ms").lower()])
    if us <= 0:
        raise UsageError(f"bad duration {text!r}: must be > 0")
    return us


def parse_endpoint(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:PORT`` for IPv6)."""
    m = re.match(r"^\[?([^\]]*?)\]?:(\d+)$", text.strip())
    if not m or not m.group(1):
        raise UsageError(f"bad endpoint {text!r}: expected HOST:PORT, e.g. {DEFAULT_MODBUS}")
    port = int(m.group(2))
    if not 0 <= port <= 65535:
        raise UsageError(f"bad port {port} in {text!r}: expected 0..65535")
    return m.group(1), port


def expand_paths(paths: Sequence[str]) -> list[Path]:
    """Files as given; a directory means every ``.st`` file below it. Missing paths: usage."""
    out: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if p.is_dir():
            found = sorted(q for q in p.rglob("*.st") if q.is_file())
            if not found:
                raise UsageError(f"{raw}: directory holds no .st file")
            out.extend(found)
        elif p.is_file():
            out.append(p)
        else:
            raise UsageError(f"{raw}: no such file or directory")
    return out


def _print_diagnostics(diags: Sequence[Any]) -> int:
    """Print every diagnostic then a count; return the number of errors."""
    errors = sum(1 for d in diags if d.severity == "error")
    warnings = len(diags) - errors
    for d in diags:
        print(str(d), file=sys.stderr)
    print(f"{errors} error(s), {warnings} warning(s)", file=sys.stderr)
    return errors


def _load(files: list[Path], args: argparse.Namespace, clock: str) -> Any:
    """Load with the clock options; print diagnostics and return None on errors."""
    from . import CheckError, load
    from .st_testing import declaration_natives

    kwargs: dict[str, Any] = {
        "natives": declaration_natives(),
        "clock": clock,
        "clock_offset_us": int(getattr(args, "clock_offset_us", 0) or 0),
        "clock_drift_ppm": float(getattr(args, "clock_drift_ppm", 0.0) or 0.0),
    }
    cycle = getattr(args, "cycle", None)
    if cycle is not None:
        kwargs["cycle_us"] = parse_duration_us(cycle)
    watchdog = getattr(args, "watchdog", None)
    if watchdog is not None:
        kwargs["watchdog_us"] = parse_duration_us(watchdog)
    try:
        rt = load(files, **kwargs)
    except CheckError as exc:
        _print_diagnostics(exc.diagnostics)
        return None
    warnings = [d for d in getattr(rt, "diagnostics", []) if d.severity == "warning"]
    for d in warnings:
        print(str(d), file=sys.stderr)
    return rt


def _fault_text(rt: Any) -> str:
    f = rt.fault
    return f"{f.file}:{f.line}: fault: {f.pou}: {f.message}"


# -- commands ----------------------------------------------------------------------------------


def cmd_check(args: argparse.Namespace) -> int:
    from . import check
    from .st_testing import declaration_natives

    files = expand_paths(args.files)
    diags = check(files, natives=declaration_natives())
    return EXIT_FAIL if _print_diagnostics(diags) else EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    files = expand_paths(args.files)
    if args.scans < 0:
        raise UsageError(f"--scans {args.scans}: expected >= 0")
    rt = _load(files, args, "virtual")
    if rt is None:
        return EXIT_FAIL
    done = rt.scan(args.scans)
    if args.dump:
        Path(args.dump).write_text(json.dumps(rt.dump(), indent=2) + "\n", encoding="utf-8")
    print(f"{done} of {args.scans} scan(s) run, t = {rt.time_us} us, state {rt.state}")
    if rt.state == "FAULT":
        print(_fault_text(rt), file=sys.stderr)
        return EXIT_FAIL
    return EXIT_OK


class _Stopper:
    """Turns SIGINT/SIGTERM into an event the serve loop waits on."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self._old: dict[int, Any] = {}

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)

    def restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)

    def _handle(self, signum: int, _frame: Any) -> None:
        logger.info("received %s, stopping", signal.Signals(signum).name)
        self.event.set()


def _stats_text(rt: Any) -> str:
    s = rt.cycle_stats.as_dict()
    return (
        f"scans {s['scans']}, cycle min/avg/max {s['min_us']:.0f}/{s['avg_us']:.0f}/"
        f"{s['max_us']:.0f} us, jitter avg/max {s['jitter_avg_us']:.0f}/{s['jitter_max_us']:.0f} us, "
        f"overruns {s['overruns']}"
    )


def serve(rt: Any, server: Any, stop: threading.Event, stats_every_s: float) -> None:
    """Scan on wall time until ``stop`` is set; log stats periodically and a fault once.

    The scans run in a thread (``rt.run_wall``: absolute deadlines on the monotonic clock); in
    FAULT the thread idles and the Modbus server keeps answering.
    """
    scanner = threading.Thread(target=rt.run_wall, args=(stop,), name="softplc-scan", daemon=True)
    scanner.start()
    next_stats = time.monotonic() + stats_every_s
    fault_logged = False
    while not stop.wait(min(0.05, stats_every_s)):
        if rt.state == "FAULT" and not fault_logged:
            f = rt.fault
            logger.error(
                "resource in FAULT: %s, %s:%s: %s; still serving Modbus",
                f.pou,
                f.file,
                f.line,
                f.message,
            )
            fault_logged = True
        elif rt.state != "FAULT":
            fault_logged = False
        if not scanner.is_alive():
            logger.error("scan thread ended unexpectedly; stopping")
            break
        now = time.monotonic()
        if now >= next_stats:
            st = server.stats
            logger.info(
                "%s; modbus requests %d, exceptions %d, refused writes %d, framing errors %d, "
                "connections %d (refused %d, idle-closed %d, paused %d times)",
                _stats_text(rt),
                st.requests,
                st.exceptions,
                st.refused_writes,
                st.framing_errors,
                st.connections,
                st.refused,
                st.idle_closed,
                st.paused,
            )
            next_stats = now + stats_every_s
    stop.set()
    scanner.join(10)


def cmd_serve(args: argparse.Namespace) -> int:
    from .modbus_server import ModbusServer, TcpLimits

    try:
        limits = TcpLimits(
            max_connections=args.max_connections,
            idle_timeout_s=args.idle_timeout,
            write_high_water=args.write_high_water,
            write_low_water=args.write_low_water,
            input_buffer=args.input_buffer,
        )
    except ValueError as exc:
        raise UsageError(f"Modbus TCP limits: {exc}") from None
    files = expand_paths(args.files)
    host, port = parse_endpoint(args.modbus) if args.modbus else (None, None)
    if args.rtu is None and host is None:
        host, port = parse_endpoint(DEFAULT_MODBUS)
    if not 1 <= args.device_id <= 247:
        raise UsageError(f"--device-id {args.device_id}: expected 1..247")
    forces = [_parse_force(text) for text in args.force]
    rt = _load(files, args, "wall")
    if rt is None:
        return EXIT_FAIL
    for name, value in forces:
        try:
            rt.force(name, value)
        except (KeyError, TypeError, ValueError) as exc:
            raise UsageError(f"--force {name}: {exc}") from None
        logger.info("forced %s = %s", name, value)
    trace = None
    if args.trace_coils:
        from .coil_trace import CoilTrace

        trace = CoilTrace(rt, args.trace_coils)
        rt.after_scan.append(trace)
        logger.info("tracing coils to %s", args.trace_coils)
    server = ModbusServer(
        rt,
        host=host or "127.0.0.1",
        port=port,
        rtu_device=args.rtu,
        baud=args.baud,
        device_id=args.device_id,
        limits=limits,
    )
    stopper = _Stopper()
    stopper.install()
    try:
        server.start()
    except (RuntimeError, TimeoutError, OSError) as exc:
        logger.error("cannot serve: %s", exc)
        stopper.restore()
        return EXIT_FAIL
    names = ", ".join(f"{lv.name} %{lv.area}" for lv in rt.located[:8])
    more = f" and {len(rt.located) - 8} more" if len(rt.located) > 8 else ""
    logger.info(
        "serving %d located variable(s) (%s%s) from %s",
        len(rt.located),
        names,
        more,
        ", ".join(str(f) for f in files),
    )
    try:
        serve(rt, server, stopper.event, args.stats_every)
    finally:
        server.stop()
        stopper.restore()
        if trace is not None:
            trace.close()
            logger.info("coil trace: %d transition(s) in %s", trace.transitions, args.trace_coils)
        logger.info("stopped; %s", _stats_text(rt))
    return EXIT_OK


def cmd_test(args: argparse.Namespace) -> int:
    from .st_testing import TestSetupError, junit_xml, run_tests

    files = expand_paths(args.dirs)
    try:
        report = run_tests(files, max_scans=args.max_scans)
    except TestSetupError as exc:
        if exc.diagnostics:
            _print_diagnostics(exc.diagnostics)
        else:
            print(str(exc), file=sys.stderr)
        print("0 passed, 0 failed")
        return EXIT_FAIL
    for line in report.failure_lines():
        print(line)
    if args.junit:
        Path(args.junit).write_text(junit_xml(report), encoding="utf-8")
    print(report.summary_line())
    return EXIT_FAIL if report.failed else EXIT_OK


def cmd_export(args: argparse.Namespace) -> int:
    from plc.export import APP_DIR, TARGETS, ExportError, export

    target = TARGETS[args.target]
    try:
        text = export(
            target.name, app=Path(args.app) if args.app else APP_DIR, platform=args.platform
        )
    except ExportError as exc:
        for line in exc.problems:
            print(line, file=sys.stderr)
        print(f"{len(exc.problems)} problem(s): nothing written for {target.name}", file=sys.stderr)
        return EXIT_FAIL
    if args.output in (None, "-"):
        sys.stdout.write(text)
    else:
        Path(args.output).write_text(text, encoding="utf-8")
        logger.info("wrote %s (%s, %d bytes)", args.output, target.summary, len(text))
    return EXIT_OK


# -- argument parsing --------------------------------------------------------------------------


def _parse_force(text: str) -> tuple[str, bool | int]:
    """``NAME=VALUE`` of --force; VALUE is TRUE/FALSE or an integer."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise UsageError(f"--force {text!r}: expected NAME=VALUE")
    v = value.strip().upper()
    if v in ("TRUE", "FALSE"):
        return name.strip(), v == "TRUE"
    try:
        return name.strip(), int(v, 0)
    except ValueError:
        raise UsageError(f"--force {text!r}: VALUE must be TRUE, FALSE or an integer") from None


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected > 0")
    return v


class _TcpLimitDefaults:
    """``TcpLimits``' defaults, without importing the server (and pymodbus) for the parser."""

    max_connections = 16
    idle_timeout_s = 60.0
    write_high_water = 64 * 1024
    write_low_water = 16 * 1024
    input_buffer = 4096


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="softplc", description="IEC 61131-3 Structured Text soft PLC")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    c = sub.add_parser("check", help="parse and check, report every error")
    c.add_argument("files", nargs="+", metavar="FILES")
    c.set_defaults(func=cmd_check)

    def clock_opts(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--cycle", help="cycle of a program without CONFIGURATION, e.g. 10ms")
        sp.add_argument("--clock-offset-us", type=int, default=0, help="PLC clock offset (us)")
        sp.add_argument("--clock-drift-ppm", type=float, default=0.0, help="PLC clock drift")
        sp.add_argument("--watchdog", help="scan time limit per task before FAULT (default 1s)")

    r = sub.add_parser("run", help="run N scans on virtual time")
    r.add_argument("files", nargs="+", metavar="FILES")
    r.add_argument("--scans", type=int, required=True, help="number of scans")
    r.add_argument("--dump", help="write every variable as JSON to this file")
    clock_opts(r)
    r.set_defaults(func=cmd_run)

    s = sub.add_parser("serve", help="run on wall time and serve Modbus TCP/RTU")
    s.add_argument("files", nargs="+", metavar="FILES")
    s.add_argument("--modbus", help=f"Modbus TCP endpoint HOST:PORT (default {DEFAULT_MODBUS})")
    s.add_argument("--rtu", help="serial device for Modbus RTU")
    s.add_argument("--baud", type=int, default=115200, help="RTU baud rate (default 115200)")
    s.add_argument("--device-id", type=int, default=1, help="RTU device id (default 1)")
    s.add_argument(
        "--force",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="force a variable before the first scan, e.g. EStopOk=TRUE for a hardware-free run "
        "(repeatable; the value is an ST literal: TRUE, FALSE or an integer)",
    )
    s.add_argument(
        "--trace-coils",
        metavar="FILE",
        help="write every change of a located BOOL output with the PLC clock as JSON lines",
    )
    s.add_argument(
        "--stats-every",
        type=_positive_float,
        default=DEFAULT_STATS_EVERY_S,
        help="seconds between cycle statistics log lines (default 10)",
    )
    lim = _TcpLimitDefaults  # test_modbus_limits checks they are TcpLimits'
    s.add_argument(
        "--max-connections",
        type=int,
        default=lim.max_connections,
        help=f"Modbus TCP connections served at once; more are closed at once "
        f"(default {lim.max_connections})",
    )
    s.add_argument(
        "--idle-timeout",
        type=float,
        default=lim.idle_timeout_s,
        metavar="SECONDS",
        help=f"close a TCP connection with no request for this long; 0 never "
        f"(default {lim.idle_timeout_s:g})",
    )
    s.add_argument(
        "--write-high-water",
        type=int,
        default=lim.write_high_water,
        metavar="BYTES",
        help="stop reading a TCP connection whose unread replies exceed this "
        f"(default {lim.write_high_water})",
    )
    s.add_argument(
        "--write-low-water",
        type=int,
        default=lim.write_low_water,
        metavar="BYTES",
        help=f"read it again below this (default {lim.write_low_water})",
    )
    s.add_argument(
        "--input-buffer",
        type=int,
        default=lim.input_buffer,
        metavar="BYTES",
        help=f"request bytes buffered per TCP connection, >= 260 (default {lim.input_buffer})",
    )
    clock_opts(s)
    s.set_defaults(func=cmd_serve)

    t = sub.add_parser("test", help="run the ST unit tests (FB_Test* suites)")
    t.add_argument("dirs", nargs="+", metavar="DIRS")
    t.add_argument("--junit", help="write JUnit XML to this file")
    t.add_argument("--max-scans", type=int, default=1000, help="scans before a test times out")
    t.set_defaults(func=cmd_test)

    from plc.export.targets import TARGET_HELP, TARGET_NAMES

    e = sub.add_parser(
        "export",
        help="write the application for another runtime (OpenPLC, PLCopen XML, CODESYS, TwinCAT)",
    )
    e.add_argument("--target", required=True, choices=TARGET_NAMES, help=TARGET_HELP)
    e.add_argument("-o", "--output", help="output file ('-' or absent: stdout)")
    e.add_argument("--app", help="application directory (default plc/st_src/app)")
    e.add_argument(
        "--platform",
        help="platform adapter: a folder name under plc/st_src/platform or a directory "
        "(default: the target's own)",
    )
    e.set_defaults(func=cmd_export)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (0 ok, 1 failures, 2 usage)."""
    try:
        args = build_parser().parse_args(argv)
    except UsageError as exc:
        print(f"softplc: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except SystemExit as exc:  # --help
        return int(exc.code or 0)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    logging.getLogger("pymodbus").setLevel(logging.ERROR)
    try:
        return int(args.func(args))
    except UsageError as exc:
        print(f"softplc: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
