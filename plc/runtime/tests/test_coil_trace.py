"""The coil trace records each located-output change once, with the PLC clock of its scan end;
``serve --force`` and ``--trace-coils`` make a hardware-free run whose outputs can be scored."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymodbus.client import ModbusTcpClient

from plc.runtime import load
from plc.runtime.coil_trace import CoilTrace, coil_names

REPO = Path(__file__).resolve().parents[3]

BLINK = """
PROGRAM main
VAR
    Enable AT %IX0.0 : BOOL;
    Lamp AT %QX0.1 : BOOL;
    Valves AT %QX1.0 : ARRAY[0..2] OF BOOL;
    n : INT;
END_VAR
n := n + 1;
IF Enable THEN
    Lamp := (n MOD 4) < 2;      (* on for two scans, off for two *)
    Valves[2] := n >= 3;
END_IF;
END_PROGRAM
"""


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "blink.st"
    p.write_text(text)
    return p


def test_names_of_scalar_and_array_coils(tmp_path: Path) -> None:
    rt = load([_write(tmp_path, BLINK)])
    assert coil_names(rt) == {
        1: "main.Lamp",
        8: "main.Valves[0]",
        9: "main.Valves[1]",
        10: "main.Valves[2]",
    }


def test_every_transition_once_with_the_clock_of_its_scan(tmp_path: Path) -> None:
    rt = load([_write(tmp_path, BLINK)], cycle_us=1000, clock_offset_us=5_000_000)
    seen: list[dict] = []
    rt.after_scan.append(CoilTrace(rt, seen.append))
    rt.scan(2)  # Enable FALSE: nothing moves
    assert seen == []
    rt.force("main.Enable", True)
    rt.scan(6)  # scans 3..8 (n = 3..8)
    # n=3: Lamp FALSE (3 MOD 4 = 3), Valves[2] TRUE; n=4: Lamp TRUE; n=6: Lamp FALSE; n=8: TRUE
    got = [(r["name"], r["value"]) for r in seen]
    assert got == [
        ("main.Valves[2]", True),
        ("main.Lamp", True),
        ("main.Lamp", False),
        ("main.Lamp", True),
    ]
    # the clock is the PLC clock (offset included) during the scan that published the change
    # (the virtual clock advances after the scan): scan k (1-based) runs at (k-1) ms
    assert [r["t_plc_us"] for r in seen] == [5_002_000, 5_003_000, 5_005_000, 5_007_000]
    assert {r["coil"] for r in seen} == {1, 10}


def test_trace_to_file(tmp_path: Path) -> None:
    rt = load([_write(tmp_path, BLINK)], cycle_us=1000)
    out = tmp_path / "trace.jsonl"
    trace = CoilTrace(rt, out)
    rt.after_scan.append(trace)
    rt.force("main.Enable", True)
    rt.scan(5)
    trace.close()
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    assert len(lines) == trace.transitions == 4  # Lamp on, Lamp off + Valves[2] on, Lamp on
    first = dict(lines[0])
    assert first.pop("t_mono_ns") > 0
    assert first == {"t_plc_us": 0, "name": "main.Lamp", "coil": 1, "value": True}


def test_a_program_without_coils_is_refused(tmp_path: Path) -> None:
    rt = load([_write(tmp_path, "PROGRAM main VAR n : INT; END_VAR n := n + 1; END_PROGRAM")])
    with pytest.raises(ValueError, match="no located %QX"):
        CoilTrace(rt, lambda rec: None)


@pytest.mark.process
def test_serve_force_and_trace(tmp_path: Path, free_port: int) -> None:
    src = _write(tmp_path, BLINK)
    out = tmp_path / "serve-trace.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "plc.runtime", "serve", str(src), "--modbus",
         f"127.0.0.1:{free_port}", "--cycle", "2ms", "--force", "main.Enable=TRUE",
         "--trace-coils", str(out)],
        cwd=REPO, env=dict(os.environ, PYTHONUNBUFFERED="1"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        client = ModbusTcpClient("127.0.0.1", port=free_port, timeout=2, retries=0)
        deadline = time.monotonic() + 30
        while not client.connect():
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "serve did not start"
            time.sleep(0.05)
        try:
            # the forced input makes the program switch coils: wait until Valves[2] is on
            while not client.read_coils(10, count=1).bits[0]:
                assert time.monotonic() < deadline, "Valves[2] never switched on"
        finally:
            client.close()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert "forced main.Enable = True" in err
    recs = [json.loads(x) for x in out.read_text().splitlines()]
    assert ("main.Valves[2]", True) in [(r["name"], r["value"]) for r in recs]
    times = [r["t_plc_us"] for r in recs]
    assert times == sorted(times)
    mono = [r["t_mono_ns"] for r in recs]
    assert mono == sorted(mono) and mono[-1] <= time.monotonic_ns()


def test_serve_force_errors(tmp_path: Path) -> None:
    from plc.runtime.cli import main

    src = _write(tmp_path, BLINK)
    assert main(["serve", str(src), "--force", "Enable"]) == 2
    assert main(["serve", str(src), "--force", "Enable=maybe"]) == 2
