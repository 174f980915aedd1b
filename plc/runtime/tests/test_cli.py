"""The ``softplc`` command line: check, run, serve, test; exit codes and output formats."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymodbus.client import ModbusSerialClient, ModbusTcpClient

from plc.runtime.cli import main, parse_duration_us, parse_endpoint

REPO = Path(__file__).resolve().parents[3]

GOOD = """
PROGRAM main
VAR
    n : INT;
    t : TIME := T#1s500ms;
    s : STRING := 'hi';
    arr : ARRAY[0..2] OF INT := [1, 2, 3];
    r : REAL := 0.5;
    flag : BOOL;
    q AT %QW2 : INT;
    m AT %MW0 : INT;
END_VAR
n := n + 1;
flag := n > 2;
q := n * 10 + m;
END_PROGRAM
"""

BAD = """PROGRAM main
VAR
    x : INT;
END_VAR
x := y;
x := zz + 1;
x := TRUE;
END_PROGRAM
"""

FAULTS = """PROGRAM main
VAR
    n : INT;
    zero : INT;
    q AT %QW0 : INT;
END_VAR
n := n + 1;
q := 7;
IF n >= 3 THEN
    n := n / zero;
END_IF;
END_PROGRAM
"""


def test_check_ok_and_directory_expansion(write_st, tmp_path: Path, capsys) -> None:
    write_st("src/a/good.st", GOOD)
    write_st("src/b/other.txt", "not ST")
    # a test suite beside the application checks and loads too (the asserts are declared)
    write_st(
        "src/tests/FB_TestGood.st",
        "FUNCTION_BLOCK FB_TestGood\nTEST('T');\n"
        "AssertTrue(Condition := TRUE, Message := 'ok');\nTEST_FINISHED();\nEND_FUNCTION_BLOCK\n",
    )
    assert main(["check", str(tmp_path / "src")]) == 0
    assert "0 error(s)" in capsys.readouterr().err
    assert main(["run", str(tmp_path / "src"), "--scans", "1"]) == 0


def test_check_reports_every_error_then_a_count(write_st, capsys) -> None:
    p = write_st("bad.st", BAD)
    assert main(["check", str(p)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    errors = [ln for ln in err if ": error: " in ln]
    assert len(errors) >= 3
    for ln in errors:
        file, line, col, rest = ln.split(":", 3)
        assert file == str(p) and line.isdigit() and col.isdigit() and rest.startswith(" error: ")
    lines = {int(ln.split(":")[1]) for ln in errors}
    assert {5, 6, 7} <= lines
    assert err[-1] == f"{len(errors)} error(s), 0 warning(s)"


def test_run_dump_json(write_st, tmp_path: Path, capsys) -> None:
    p = write_st("good.st", GOOD)
    out = tmp_path / "out.json"
    assert main(["run", str(p), "--scans", "4", "--dump", str(out)]) == 0
    assert "4 of 4 scan(s) run" in capsys.readouterr().out
    dump = json.loads(out.read_text(encoding="utf-8"))
    assert dump["main.n"] == 4
    assert dump["main.flag"] is True
    assert dump["main.t"] == 1_500_000
    assert dump["main.s"] == "hi"
    assert dump["main.arr"] == [1, 2, 3]
    assert dump["main.r"] == 0.5
    assert dump["main.q"] == 40


def test_run_cycle_and_clock_options(write_st, tmp_path: Path) -> None:
    """--cycle sets the default task interval; the PLC clock gets the offset and the drift."""
    p = write_st(
        "clock.st",
        "PROGRAM main\nVAR\n    now : LINT;\n    t : TON;\nEND_VAR\n"
        "now := SOFTPLC_CLOCK_US();\nt(IN := TRUE, PT := T#1h);\nEND_PROGRAM\n",
    )
    out = tmp_path / "clock.json"
    argv = ["run", str(p), "--scans", "3", "--cycle", "20ms", "--dump", str(out)]
    assert main([*argv, "--clock-offset-us", "500", "--clock-drift-ppm", "1000"]) == 0
    dump = json.loads(out.read_text(encoding="utf-8"))
    # third scan starts at t = 2 * 20 ms: clock = 500 + 40000 * 1.001
    assert dump["main.now"] == 500 + 40_040
    assert dump["main.t"]["ET"] == 40_000


def test_run_watchdog_option(write_st, capsys) -> None:
    p = write_st(
        "loop.st",
        "PROGRAM main\nVAR\n    go : BOOL := TRUE;\n    n : DINT;\nEND_VAR\n"
        "WHILE go DO\n    n := n + 1;\nEND_WHILE;\nEND_PROGRAM\n",
    )
    assert main(["run", str(p), "--scans", "2", "--watchdog", "50ms"]) == 1
    err = capsys.readouterr().err
    assert "watchdog" in err and f"{p}:" in err


def test_run_fault_exit_1(write_st, capsys) -> None:
    p = write_st("faults.st", FAULTS)
    assert main(["run", str(p), "--scans", "5"]) == 1
    captured = capsys.readouterr()
    assert "3 of 5 scan(s) run" in captured.out  # the third scan faulted: no more scans
    err = captured.err
    assert f"{p}:10: fault: " in err
    assert "main" in err.lower()


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["frobnicate"],
        ["run", "x.st"],  # --scans missing
        ["check", "/nonexistent/file.st"],
        ["run", "GOOD", "--scans", "1", "--cycle", "fast"],
        ["serve", "GOOD", "--modbus", "nohostport"],
    ],
)
def test_usage_errors_exit_2(argv: list[str], write_st, capsys) -> None:
    p = write_st("good.st", GOOD)
    argv = [str(p) if a == "GOOD" else a for a in argv]
    assert main(argv) == 2
    assert "error" in capsys.readouterr().err


def test_parsers() -> None:
    assert parse_duration_us("10ms") == 10_000
    assert parse_duration_us("T#2.5ms") == 2_500
    assert parse_duration_us("500us") == 500
    assert parse_duration_us("1s") == 1_000_000
    assert parse_duration_us("20") == 20_000
    assert parse_endpoint("127.0.0.1:5020") == ("127.0.0.1", 5020)
    assert parse_endpoint("[::1]:502") == ("::1", 502)


def test_test_command_output_and_junit(tmp_path: Path, capsys) -> None:
    d = tmp_path / "tests"
    d.mkdir()
    (d / "t.st").write_text(
        "FUNCTION_BLOCK FB_TestOne\n"
        "TEST('Good');\nAssertEquals_DINT(Expected := 3, Actual := 1 + 2, Message := 'sum');\n"
        "TEST_FINISHED();\n"
        "TEST('Bad');\nAssertEquals_DINT(Expected := 4, Actual := 1 + 2, Message := 'wrong');\n"
        "TEST_FINISHED();\nEND_FUNCTION_BLOCK\n",
        encoding="utf-8",
    )
    junit = tmp_path / "junit.xml"
    assert main(["test", str(d), "--junit", str(junit)]) == 1
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1] == "1 passed, 1 failed"
    assert any("FB_TestOne.Bad" in ln and "wrong" in ln and str(d / "t.st") in ln for ln in out)
    assert "<testsuites" in junit.read_text(encoding="utf-8")


def _wait_for_modbus(port: int, proc: subprocess.Popen, timeout_s: float = 30.0) -> ModbusTcpClient:
    deadline = time.monotonic() + timeout_s
    client = ModbusTcpClient("127.0.0.1", port=port, timeout=2, retries=0)
    while not client.connect():
        assert proc.poll() is None, f"serve exited early: {proc.communicate()[1]}"
        assert time.monotonic() < deadline, "serve did not start listening"
        time.sleep(0.05)
    return client


def _serve(args: list[str]) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "plc.runtime", "serve", *args],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.process
def test_serve_runs_on_wall_time_and_stops_on_sigterm(write_st, free_port: int) -> None:
    p = write_st("good.st", GOOD)
    proc = _serve(
        [str(p), "--modbus", f"127.0.0.1:{free_port}", "--cycle", "5ms", "--stats-every", "0.2"]
    )
    try:
        c = _wait_for_modbus(free_port, proc)
        try:
            assert not c.write_register(1024, 1000).isError()  # %MW0 = m
            first = c.read_holding_registers(2, count=1).registers[0]
            seen = first
            deadline = time.monotonic() + 20
            while seen == first and time.monotonic() < deadline:  # the scans go on
                seen = c.read_holding_registers(2, count=1).registers[0]
            assert seen != first
            assert seen >= 1000  # q := n * 10 + m with the m written above
        finally:
            c.close()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert f"127.0.0.1:{free_port}" in err
    assert "cycle min/avg/max" in err
    assert "stopped" in err


@pytest.mark.process
def test_serve_rtu(write_st, pty_pair) -> None:
    """serve --rtu DEVICE --baud --device-id: Modbus RTU only, on the given id."""
    dev_server, dev_client = pty_pair
    p = write_st("good.st", GOOD)
    proc = _serve([str(p), "--rtu", dev_server, "--baud", "57600", "--device-id", "7"])
    log = _LogReader(proc)
    try:
        assert log.wait_for("Modbus RTU serving"), log.lines
        c = ModbusSerialClient(dev_client, baudrate=57600, timeout=1, retries=0)
        assert c.connect()
        try:
            assert not c.write_register(1024, 2000, device_id=7).isError()  # m
            deadline = time.monotonic() + 20
            q = 0
            while q < 2000 and time.monotonic() < deadline:  # q := n * 10 + m, next scans
                q = c.read_holding_registers(2, count=1, device_id=7).registers[0]
            assert q >= 2000
        finally:
            c.close()
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = log.text()
    assert proc.returncode == 0, err
    assert f"{dev_server} at 57600 baud, device id 7" in err
    assert "Modbus TCP" not in err  # --rtu alone serves no TCP


class _LogReader:
    """Collects a process's stderr lines in a thread; lets a test wait for a line."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._run, args=(proc,), daemon=True)
        self._thread.start()

    def _run(self, proc: subprocess.Popen) -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            with self._cond:
                self.lines.append(line)
                self._cond.notify_all()
        with self._cond:
            self.lines.append("")  # EOF marker
            self._cond.notify_all()

    def wait_for(self, text: str, timeout_s: float = 20.0) -> bool:
        with self._cond:
            return self._cond.wait_for(
                lambda: any(text in ln for ln in self.lines) or "" in self.lines, timeout_s
            ) and any(text in ln for ln in self.lines)

    def text(self) -> str:
        self._thread.join(20)
        return "".join(self.lines)


@pytest.mark.process
def test_serve_keeps_serving_in_fault(write_st, free_port: int) -> None:
    p = write_st("faults.st", FAULTS)
    proc = _serve([str(p), "--modbus", f"127.0.0.1:{free_port}", "--cycle", "5ms"])
    log = _LogReader(proc)
    try:
        c = _wait_for_modbus(free_port, proc)
        try:
            assert log.wait_for("still serving Modbus"), log.lines
            # in FAULT, Modbus still answers, with the outputs of the last complete scan
            for _ in range(5):
                assert c.read_holding_registers(0, count=1).registers == [7]
            assert not c.write_register(1024, 1).isError()
        finally:
            c.close()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = log.text()
    assert proc.returncode == 0, err
    assert "FAULT" in err and f"{p}:10" in err


@pytest.mark.process
def test_python_m_entry_point(write_st) -> None:
    p = write_st("bad.st", BAD)
    res = subprocess.run(
        [sys.executable, "-m", "plc.runtime", "check", str(p)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 1
    assert f"{p}:5:" in res.stderr
