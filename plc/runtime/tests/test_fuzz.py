"""Property tests: mutated and random sources give diagnostics or run, never an uncaught Python
exception; random Modbus traffic never stops the runtime. Bounded to a few seconds each."""

from __future__ import annotations

import random
import re
import socket
import struct
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from plc.runtime import CheckError, check, load
from plc.runtime.modbus_server import ModbusServer

CORPUS = sorted((Path(__file__).parent / "corpus").glob("*.st"))
# the endless-loop case relies on the watchdog; mutants of it would only test the watchdog's time
SOURCES = [p.read_text(encoding="utf-8") for p in CORPUS if "watchdog" not in p.name]
TOKEN = re.compile(r"\s+|[A-Za-z_]\w*|\d[\w.#]*|'[^']*'|:=|=>|<=|>=|<>|\*\*|\(\*|\*\)|.", re.S)
EXTRA_TOKENS = (
    "IF THEN END_IF FOR := ; ( ) [ ] .. END_VAR VAR ARRAY OF STRUCT END_STRUCT CASE WHILE DO "
    "REPEAT UNTIL EXIT RETURN T#5ms 16#FF 's' x 1.5E3 %QW3 AT {pragma} (* *) NOT MOD ** => "
    "FUNCTION_BLOCK END_PROGRAM - 0 32767 TRUE"
).split()
SCANS = 3
WATCHDOG_US = 50_000  # mutants may loop forever: the watchdog ends them quickly

FUZZ = settings(
    max_examples=30,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


def _exercise(text: str, tmp_path: Path) -> None:
    """check, then load and scan when the source is clean: any outcome but a crash is fine."""
    p = tmp_path / "fuzz.st"
    p.write_text(text, encoding="utf-8", errors="surrogateescape")
    diags = check([p])
    for d in diags:
        assert d.severity in ("error", "warning")
        assert isinstance(d.line, int) and isinstance(d.message, str) and d.message
    if any(d.severity == "error" for d in diags):
        with pytest.raises(CheckError):
            load([p])
        return
    rt = load([p], clock="virtual", watchdog_us=WATCHDOG_US)
    rt.scan(SCANS)
    assert rt.state in ("RUN", "FAULT", "STOP")
    if rt.state == "FAULT":
        assert rt.fault is not None and rt.fault.message
    rt.dump()


@st.composite
def mutated_source(draw: st.DrawFn) -> str:
    src = draw(st.sampled_from(SOURCES))
    tokens = TOKEN.findall(src)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["delete", "insert", "duplicate", "swap"]))
        i = draw(st.integers(0, max(0, len(tokens) - 1)))
        if op == "delete" and tokens:
            del tokens[i]
        elif op == "insert":
            tokens.insert(i, " " + draw(st.sampled_from(EXTRA_TOKENS)) + " ")
        elif op == "duplicate" and tokens:
            tokens.insert(i, tokens[i])
        elif op == "swap" and len(tokens) > 1:
            j = draw(st.integers(0, len(tokens) - 1))
            tokens[i], tokens[j] = tokens[j], tokens[i]
    return "".join(tokens)


@FUZZ
@given(src=mutated_source())
def test_mutated_corpus_sources(src: str, tmp_path: Path) -> None:
    _exercise(src, tmp_path)


@settings(FUZZ, max_examples=40)
@given(data=st.binary(max_size=300))
def test_random_bytes(data: bytes, tmp_path: Path) -> None:
    _exercise(data.decode("utf-8", errors="replace"), tmp_path)


@settings(FUZZ, max_examples=25)
@given(
    src=st.sampled_from(SOURCES),
    pos=st.integers(0, 10_000),
    junk=st.binary(min_size=1, max_size=8),
)
def test_random_bytes_spliced_into_corpus(src: str, pos: int, junk: bytes, tmp_path: Path) -> None:
    pos %= len(src) + 1
    _exercise(src[:pos] + junk.decode("latin-1") + src[pos:], tmp_path)


# -- Modbus ------------------------------------------------------------------------------------

PROGRAM = """
PROGRAM main
VAR
    mbx AT %MW0 : ARRAY[0..9] OF WORD;
    d AT %MD0 : DINT;
    l AT %ML0 : LINT;
    c AT %QX0.0 : ARRAY[0..7] OF BOOL;
    i AT %IW0 : INT;
    x AT %IX0.0 : BOOL;
    q AT %QW0 : WORD;
    scans : DINT;
END_VAR
scans := scans + 1;
q := mbx[0];
END_PROGRAM
"""


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[object, ModbusServer]]:
    p = tmp_path_factory.mktemp("fuzz_modbus") / "p.st"
    p.write_text(PROGRAM, encoding="utf-8")
    rt = load([p], clock="virtual")
    stop = threading.Event()
    died: list[BaseException] = []

    def scanner() -> None:
        try:
            while not stop.is_set():
                rt.scan(1)
        except BaseException as exc:  # noqa: BLE001 - reported by the tests through `died`
            died.append(exc)
            raise

    rt.scanner_died = died  # type: ignore[attr-defined]
    server = ModbusServer(rt, port=0)
    server.start()
    th = threading.Thread(target=scanner, daemon=True)
    th.start()
    try:
        yield rt, server
    finally:
        stop.set()
        th.join(10)
        server.stop()


def _valid_round_trip(addr: tuple[str, int], value: int) -> None:
    """After any abuse: a fresh connection writes and reads back one register."""
    with socket.create_connection(addr, timeout=3) as s:
        s.sendall(struct.pack(">HHHBBHHBH", 1, 0, 9, 1, 16, 1030, 1, 2, value))
        assert len(s.recv(256)) >= 12
        s.sendall(struct.pack(">HHHBBHH", 2, 0, 6, 1, 3, 1030, 1))
        resp = s.recv(256)
        assert resp[7:9] == bytes([3, 2]) and struct.unpack(">H", resp[9:11])[0] == value


@settings(FUZZ, max_examples=80)
@given(
    fc=st.integers(0, 255),
    address=st.integers(0, 0xFFFF),
    count=st.integers(0, 0xFFFF),
    tail=st.binary(max_size=40),
    unit=st.integers(0, 255),
)
def test_random_modbus_requests(
    served, fc: int, address: int, count: int, tail: bytes, unit: int
) -> None:
    rt, server = served
    assert server.tcp_address is not None
    pdu = struct.pack(">BHH", fc, address, count) + tail
    with socket.create_connection(server.tcp_address, timeout=3) as s:
        s.sendall(struct.pack(">HHHB", 9, 0, len(pdu) + 1, unit) + pdu)
        s.settimeout(0.3)
        try:
            resp = s.recv(512)
        except TimeoutError:
            resp = b""  # no answer is acceptable for a frame the server cannot parse
        if resp:
            assert resp[:2] == b"\x00\x09"  # the answer belongs to this transaction
            assert resp[7] in (fc, fc | 0x80, (fc & 0x7F) | 0x80)
    before = rt.get("main.scans")
    _valid_round_trip(server.tcp_address, address & 0xFFFF)
    assert rt.state == "RUN"
    assert rt.get("main.scans") >= before


@pytest.mark.slow
@settings(FUZZ, max_examples=40)
@given(frame=st.binary(min_size=1, max_size=300))
def test_raw_malformed_frames(served, frame: bytes) -> None:
    rt, server = served
    assert server.tcp_address is not None
    with socket.create_connection(server.tcp_address, timeout=3) as s:
        s.sendall(frame)
        s.settimeout(0.1)
        try:
            s.recv(512)
        except TimeoutError:
            pass
    _valid_round_trip(server.tcp_address, len(frame))
    assert rt.state == "RUN"


def test_scans_progress_under_traffic(served) -> None:
    """The runtime keeps scanning while a burst of random requests hits it."""
    rt, server = served
    assert server.tcp_address is not None
    rng = random.Random(7)
    start = rt.get("main.scans")
    with socket.create_connection(server.tcp_address, timeout=3) as s:
        for k in range(200):
            fc = rng.choice([1, 2, 3, 4, 5, 6, 15, 16, 22, 23, 43, 99])
            pdu = struct.pack(">BHH", fc, rng.randrange(0, 9000), rng.randrange(0, 130))
            s.sendall(struct.pack(">HHHB", k, 0, len(pdu) + 1, 1) + pdu)
    _valid_round_trip(server.tcp_address, 4242)
    assert rt.state == "RUN", rt.fault
    # the scanning thread goes on: wait (bounded) for its next scan rather than assume timing
    deadline = time.monotonic() + 10
    while rt.get("main.scans") <= start and time.monotonic() < deadline:
        time.sleep(0.001)
    assert not rt.scanner_died, rt.scanner_died
    assert rt.get("main.scans") > start
