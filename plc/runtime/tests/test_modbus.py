"""The Modbus server against a real runtime: OpenPLC's map, exceptions, atomicity, clients, RTU."""

from __future__ import annotations

import socket
import struct
import threading
from collections.abc import Iterator

import pytest
from pymodbus.client import ModbusSerialClient, ModbusTcpClient
from pymodbus.exceptions import ModbusIOException

from plc.runtime import load
from plc.runtime.modbus_server import ModbusServer

MAP_PROGRAM = """
PROGRAM main
VAR
    in_bit AT %IX1.2 : BOOL;          (* discrete input 10 *)
    out_bit AT %QX0.5 : BOOL;         (* coil 5 *)
    out_bits AT %QX2.0 : ARRAY[0..3] OF BOOL;   (* coils 16..19 *)
    in_word AT %IW7 : INT;            (* input register 7 *)
    out_word AT %QW3 : INT;           (* holding 3 *)
    mem_word AT %MW4 : WORD;          (* holding 1028 *)
    mem_dint AT %MD5 : DINT;          (* holding 2058, 2059 *)
    mem_lint AT %ML6 : LINT;          (* holding 4120 .. 4123 *)
    mem_arr AT %MW100 : ARRAY[0..121] OF WORD;   (* holding 1124 .. 1245 *)
    echo_word AT %QW10 : WORD;        (* holding 10: copy of mem_word *)
    echo_dint AT %MD20 : DINT;        (* holding 2088, 2089: mem_dint + 1 *)
    scans : DINT;
END_VAR
scans := scans + 1;
out_bit := in_bit;
out_bits[0] := TRUE;
out_bits[3] := NOT in_bit;
out_word := in_word * 2;
echo_word := mem_word;
echo_dint := mem_dint + 1;
END_PROGRAM
"""

TORN_PROGRAM = """
PROGRAM main
VAR
    mbx AT %MW0 : ARRAY[0..121] OF WORD;    (* holding 1024 .. 1145, written by the test *)
    out AT %QW0 : ARRAY[0..99] OF WORD;     (* holding 0 .. 99, read by the test *)
    torn : DINT;                            (* scans that saw a half-written batch *)
    scans : DINT;
    i : INT;
END_VAR
scans := scans + 1;
FOR i := 1 TO 121 DO
    IF mbx[i] <> mbx[0] THEN
        torn := torn + 1;
        EXIT;
    END_IF;
END_FOR;
FOR i := 0 TO 99 DO
    out[i] := DINT_TO_WORD(scans);
END_FOR;
END_PROGRAM
"""


def _client(server: ModbusServer) -> ModbusTcpClient:
    assert server.tcp_address is not None
    host, port = server.tcp_address
    c = ModbusTcpClient(host, port=port, timeout=3, retries=0)
    assert c.connect()
    return c


@pytest.fixture
def mapped(write_st) -> Iterator[tuple[object, ModbusServer]]:
    rt = load([write_st("map.st", MAP_PROGRAM)], clock="virtual")
    server = ModbusServer(rt, port=0)
    server.start()
    try:
        yield rt, server
    finally:
        server.stop()


def test_map_outputs_and_memory_follow_openplc(mapped) -> None:
    rt, server = mapped
    rt.force("main.in_bit", True)
    rt.force("main.in_word", -21)
    rt.scan(1)
    c = _client(server)
    try:
        coils = c.read_coils(0, count=24).bits[:24]
        assert coils[5] is True  # %QX0.5 = in_bit
        assert coils[16:20] == [True, False, False, False]  # %QX2.0.. (NOT in_bit at [3])
        assert [i for i, b in enumerate(coils) if b] == [5, 16]
        # %QW3 = in_word * 2 = -42 as two's complement
        assert c.read_holding_registers(3, count=1).registers == [(-42) & 0xFFFF]
        # memory written over Modbus lands in the variables at the next scan
        assert not c.write_register(1028, 0xBEEF).isError()  # %MW4
        assert not c.write_registers(2058, [0xFFFF, 0xFFFE]).isError()  # %MD5 = -2
        assert not c.write_registers(4120, [0x0001, 0x0002, 0x0003, 0x0004]).isError()  # %ML6
        rt.scan(1)
        assert rt.get("main.mem_word") == 0xBEEF
        assert rt.get("main.mem_dint") == -2
        assert rt.get("main.mem_lint") == 0x0001_0002_0003_0004
        assert c.read_holding_registers(10, count=1).registers == [0xBEEF]  # echo_word %QW10
        # %MD20 = mem_dint + 1 = -1: high word first
        assert c.read_holding_registers(2088, count=2).registers == [0xFFFF, 0xFFFF]
        assert not c.write_registers(2058, [0x1234, 0x5678]).isError()
        rt.scan(1)
        assert rt.get("main.mem_dint") == 0x12345678
        assert c.read_holding_registers(2088, count=2).registers == [0x1234, 0x5679]
        assert c.read_holding_registers(4120, count=4).registers == [1, 2, 3, 4]
    finally:
        c.close()


def test_inputs_are_read_only_tables(mapped) -> None:
    """Inputs come from the image (set by a simulator); Modbus reads them, the program sees them."""
    rt, server = mapped
    with rt.io_lock:  # what a simulator does: write the input tables of the image
        rt.image.write("discrete_inputs", 10, [True])  # %IX1.2 -> 1*8+2
        rt.image.write("input_registers", 7, [1234])  # %IW7
    rt.scan(1)
    assert rt.get("main.in_bit") is True and rt.get("main.in_word") == 1234
    c = _client(server)
    try:
        di = c.read_discrete_inputs(0, count=16).bits[:16]
        assert [i for i, b in enumerate(di) if b] == [10]
        assert c.read_input_registers(7, count=1).registers == [1234]
        assert c.read_input_registers(0, count=7).registers == [0] * 7  # unmapped: zeros
        assert c.read_coils(5, count=1).bits[0] is True  # out_bit := in_bit
        assert c.read_holding_registers(3, count=1).registers == [2468]  # out_word := in_word * 2
    finally:
        c.close()


def test_output_writes_are_refused(mapped) -> None:
    """Located outputs (%QX, %QW) belong to the program: every function code that would write
    one is answered exception 2 and writes nothing, not even the request's other addresses
    (OpenPLC accepts them: docs/softplc.md)."""
    rt, server = mapped
    rt.force("main.in_bit", True)
    rt.force("main.in_word", 21)
    rt.scan(1)
    c = _client(server)
    try:
        before_co = c.read_coils(0, count=24).bits[:24]
        before_hr = c.read_holding_registers(0, count=12).registers
        for rr in (
            c.write_register(3, 999),  # %QW3
            c.write_registers(2, [7, 7, 7]),  # 2 and 4 unmapped, 3 is %QW3: all refused
            c.mask_write_register(address=10, and_mask=0, or_mask=0xFFFF),  # %QW10
            c.readwrite_registers(read_address=0, read_count=1, write_address=3, values=[1]),
            c.write_coil(5, False),  # %QX0.5
            c.write_coils(14, [True] * 8),  # 14, 15 unmapped, 16..19 %QX2.0.., 20, 21
        ):
            assert rr.isError() and rr.exception_code == 2
        assert c.read_coils(0, count=24).bits[:24] == before_co
        assert c.read_holding_registers(0, count=12).registers == before_hr
        assert server.stats.refused_writes == 6
        rt.scan(1)  # the program's logic reads its own values
        assert rt.get("main.out_bit") is True and rt.get("main.out_word") == 42
        assert rt.get("main.out_bits") == [True, False, False, False]
        # addresses next to the outputs that no output maps are writable as before
        assert not c.write_coils(20, [True, True]).isError()
        assert not c.write_register(4, 5).isError()
        assert c.read_holding_registers(4, count=1).registers == [5]
    finally:
        c.close()


def test_unmapped_addresses_in_tables_read_zero(mapped) -> None:
    rt, server = mapped
    rt.scan(1)
    c = _client(server)
    try:
        assert c.read_holding_registers(500, count=10).registers == [0] * 10
        assert c.read_holding_registers(8191, count=1).registers == [0]
        assert c.read_coils(8000, count=100).bits[:100] == [False] * 100
        assert not c.write_register(600, 77).isError()  # accepted
    finally:
        c.close()


def _raw(sock: socket.socket, tid: int, pdu: bytes, unit: int = 1) -> bytes:
    sock.sendall(struct.pack(">HHHB", tid, 0, len(pdu) + 1, unit) + pdu)
    head = b""
    while len(head) < 7:
        chunk = sock.recv(7 - len(head))
        assert chunk, "connection closed"
        head += chunk
    _, _, length, _ = struct.unpack(">HHHB", head)
    body = b""
    while len(body) < length - 1:
        chunk = sock.recv(length - 1 - len(body))
        assert chunk, "connection closed"
        body += chunk
    return body


@pytest.mark.parametrize(
    ("pdu", "expected"),
    [
        (struct.pack(">BHH", 3, 8192, 1), bytes([0x83, 2])),  # beyond the holding table
        (struct.pack(">BHH", 3, 8190, 3), bytes([0x83, 2])),  # its last element beyond
        (struct.pack(">BHH", 4, 1024, 1), bytes([0x84, 2])),  # beyond the input registers
        (struct.pack(">BHH", 1, 8192, 1), bytes([0x81, 2])),  # beyond the coils
        (struct.pack(">BHH", 2, 8191, 2), bytes([0x82, 2])),  # beyond the discrete inputs
        (struct.pack(">BHH", 3, 0, 0), bytes([0x83, 3])),  # count 0
        (struct.pack(">BHH", 3, 0, 126), bytes([0x83, 3])),  # count above 125
        (struct.pack(">BHH", 1, 0, 2001), bytes([0x81, 3])),  # bits above 2000
        (struct.pack(">BHH", 2, 0, 2001), bytes([0x82, 3])),  # discrete inputs above 2000
        (struct.pack(">BHH", 4, 0, 126), bytes([0x84, 3])),  # input registers above 125
        (struct.pack(">BHH", 2, 0, 0), bytes([0x82, 3])),  # count 0
        # FC16 of 124 registers: its 248 data bytes do not fit the longest PDU (253 bytes),
        # so the count is what is wrong (a longer frame is a framing error: test_framing_*)
        (struct.pack(">BHHB", 16, 1024, 124, 246) + bytes(246), bytes([0x90, 3])),
        (struct.pack(">BHHB", 16, 0, 2, 3) + bytes(3), bytes([0x90, 3])),  # bad byte count
        (bytes([0x63, 0, 0, 0, 1]), bytes([0xE3, 1])),  # unknown function code
        (struct.pack(">BHH", 5, 0, 0x1234), bytes([0x85, 3])),  # FC5 value not ON/OFF
        (struct.pack(">BHHB", 15, 0, 9, 1) + b"\xff", bytes([0x8F, 3])),  # 9 coils, 1 byte
        (struct.pack(">BHHHHB", 23, 1024, 0, 1025, 1, 2) + b"\x00\x07", bytes([0x97, 3])),
        (struct.pack(">BHH", 6, 9000, 1), bytes([0x86, 2])),  # FC6 beyond the table
    ],
)
def test_exceptions(mapped, pdu: bytes, expected: bytes) -> None:
    rt, server = mapped
    assert server.tcp_address is not None
    with socket.create_connection(server.tcp_address, timeout=3) as s:
        assert _raw(s, 7, pdu) == expected
        # the same connection still answers a valid request
        ok = _raw(s, 8, struct.pack(">BHH", 3, 0, 1))
        assert ok[:2] == bytes([3, 2])
    rt.scan(1)
    assert rt.state == "RUN"


def test_pipelined_tcp_requests_are_all_answered_in_order(mapped) -> None:
    """Several requests in one TCP segment: each is answered, in order (Modbus TCP allows
    several outstanding transactions)."""
    rt, server = mapped
    assert server.tcp_address is not None
    frames = b"".join(
        struct.pack(">HHHB", tid, 0, 6, 1) + struct.pack(">BHH", 6, 1124 + tid, tid * 11)
        for tid in (1, 2, 3)
    )
    with socket.create_connection(server.tcp_address, timeout=3) as s:
        s.sendall(frames)
        got = b""
        while len(got) < 3 * 12:
            chunk = s.recv(256)
            assert chunk, "connection closed"
            got += chunk
    tids = [struct.unpack(">H", got[i : i + 2])[0] for i in range(0, 36, 12)]
    assert tids == [1, 2, 3]
    rt.scan(1)
    assert [rt.get(f"main.mem_arr[{k}]") for k in (1, 2, 3)] == [11, 22, 33]


def test_single_writes_mask_and_read_write(mapped) -> None:
    """FC 5, 6, 15, 22 and 23 reach the variables like FC 16 does (coils no output maps)."""
    rt, server = mapped
    c = _client(server)
    try:
        assert not c.write_coil(6, True).isError()
        assert not c.write_coils(24, [False, True, True]).isError()
        assert c.read_coils(24, count=3).bits[:3] == [False, True, True]
        assert c.read_coils(6, count=1).bits[0] is True
        assert not c.write_register(1028, 0x00F0).isError()  # %MW4
        # FC22: (current AND and_mask) OR (or_mask AND NOT and_mask)
        assert not c.mask_write_register(address=1028, and_mask=0x00FF, or_mask=0x0F00).isError()
        assert c.read_holding_registers(1028, count=1).registers == [0x0FF0]
        rr = c.readwrite_registers(
            read_address=1028, read_count=1, write_address=1124, values=[11, 12]
        )
        assert rr.registers == [0x0FF0]
        rt.scan(1)
        assert rt.get("main.mem_word") == 0x0FF0
        assert rt.get("main.mem_arr[0]") == 11 and rt.get("main.mem_arr[1]") == 12
    finally:
        c.close()


def test_read_write_writes_first_and_reads_before_a_scan(mapped) -> None:
    """FC23 performs its write before its read, and both land between the same two scans: the
    read shows what the program published before the write (the gateway's mailbox pipeline
    relies on it: a batch's write carries the read of the previous batch's result)."""
    rt, server = mapped
    c = _client(server)
    try:
        rr = c.readwrite_registers(
            read_address=1028, read_count=1, write_address=1028, values=[0x1234]
        )
        assert rr.registers == [0x1234]  # the write first
        rt.scan(1)
        assert c.read_holding_registers(10, count=1).registers == [0x1234]  # echo_word
        rr = c.readwrite_registers(read_address=10, read_count=1, write_address=1028, values=[7])
        assert rr.registers == [0x1234]  # no scan between the write and the read
        rt.scan(1)
        assert c.read_holding_registers(10, count=1).registers == [7]
    finally:
        c.close()


def test_fc16_batch_is_atomic_between_scans(write_st) -> None:
    """A scanning thread never sees half of a 122-word batch, nor a reader half of the output."""
    rt = load([write_st("torn.st", TORN_PROGRAM)], clock="virtual")
    stop = threading.Event()

    def scanner() -> None:
        while not stop.is_set():
            rt.scan(1)

    with ModbusServer(rt, port=0) as server:
        th = threading.Thread(target=scanner, daemon=True)
        th.start()
        c = _client(server)
        try:
            torn_reads = 0
            for k in range(1, 151):
                assert not c.write_registers(1024, [k] * 122).isError()
                regs = c.read_holding_registers(0, count=100).registers
                torn_reads += len(set(regs)) != 1
        finally:
            c.close()
            stop.set()
            th.join(10)
    assert rt.get("main.scans") > 10  # the program really ran meanwhile
    assert rt.get("main.torn") == 0
    assert torn_reads == 0
    # the last batch reaches the program at the scan after it; the scanner may have stopped
    # before that scan, so run it here (deterministically) before looking
    rt.scan(1)
    assert rt.get("main.mbx[121]") == 150


def test_several_clients_at_once(mapped) -> None:
    rt, server = mapped
    errors: list[str] = []

    def worker(n: int) -> None:
        c = _client(server)
        try:
            for k in range(40):
                base = 1124 + n * 30  # distinct words of mem_arr per client
                values = [(n * 1000 + k + j) & 0xFFFF for j in range(30)]
                if c.write_registers(base, values).isError():
                    errors.append(f"client {n}: write {k} failed")
                back = c.read_holding_registers(base, count=30).registers
                if back != values:
                    errors.append(f"client {n}: read back {k} differs")
        finally:
            c.close()

    threads = [threading.Thread(target=worker, args=(n,)) for n in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert not errors
    rt.scan(1)
    assert rt.get("main.mem_arr[0]") == (0 + 39) & 0xFFFF
    assert rt.get("main.mem_arr[90]") == (3000 + 39) & 0xFFFF


def test_served_while_in_fault(write_st) -> None:
    src = """
PROGRAM main
VAR
    d AT %MW0 : INT;
    q AT %QW0 : INT;
    r : INT;
END_VAR
q := 5;
r := 100 / d;
END_PROGRAM
"""
    rt = load([write_st("fault.st", src)], clock="virtual")
    with ModbusServer(rt, port=0) as server:
        rt.scan(1)
        assert rt.state == "FAULT"
        c = _client(server)
        try:
            assert not c.write_register(1024, 3).isError()
            assert not c.read_holding_registers(0, count=2).isError()
        finally:
            c.close()


def test_rtu_over_pseudo_terminal(write_st, pty_pair) -> None:
    dev_server, dev_client = pty_pair
    rt = load([write_st("map.st", MAP_PROGRAM)], clock="virtual")
    with ModbusServer(rt, port=None, rtu_device=dev_server, baud=115200, device_id=3):
        c = ModbusSerialClient(dev_client, baudrate=115200, timeout=0.5, retries=0)
        assert c.connect()
        try:
            assert not c.write_registers(2058, [0x0000, 0x0010], device_id=3).isError()
            rt.scan(1)
            assert rt.get("main.mem_dint") == 16
            assert c.read_holding_registers(2088, count=2, device_id=3).registers == [0, 17]
            rr = c.read_holding_registers(8192, count=1, device_id=3)
            assert rr.isError() and rr.exception_code == 2
            # another device id on the line: no answer, as on RS-485
            with pytest.raises(ModbusIOException):
                c.read_holding_registers(0, count=1, device_id=4)
            # device id 0 is a broadcast: applied, not answered
            assert c.write_register(1028, 77, device_id=0, no_response_expected=True) is None
            assert c.read_holding_registers(1028, count=1, device_id=3).registers == [77]
            assert c.read_holding_registers(2088, count=2, device_id=3).registers == [0, 17]
        finally:
            c.close()
