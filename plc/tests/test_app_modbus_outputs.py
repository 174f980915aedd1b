"""Outputs belong to the program, over Modbus: a client that writes the valve coils in AUTO is
refused, and neither the program's logic nor the on-time guard sees the write; the gateway's own
writes (%MW, %MD: heartbeat, commands, mailbox, lead times) go on working.

Before the rule, a client writing coil 7 TRUE before every scan put the unit in SAFE after
CylMaxOnMs: the runtime latched the write into CylinderValve[7], which the guard reads back.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from pymodbus.client import ModbusTcpClient

from plc.runtime.modbus_server import ModbusServer
from testkit.appdriver import ACCEPTED, F_NONE, FRONT, MODE_AUTO, AppPlc, add

CYL_MAX_ON_SCANS = 200  # CylMaxOnMs at a 1 ms scan
N_CYLINDERS, NOZZLE_COIL0, N_NOZZLES = 18, 24, 9  # %QX0.0.., %QX3.0..


@pytest.fixture
def served(auto: AppPlc) -> Iterator[tuple[AppPlc, ModbusServer, ModbusTcpClient]]:
    with ModbusServer(auto.rt, port=0) as server:
        assert server.tcp_address is not None
        host, port = server.tcp_address
        c = ModbusTcpClient(host, port=port, timeout=3, retries=0)
        assert c.connect()
        try:
            yield auto, server, c
        finally:
            c.close()


def _holding(plc: AppPlc, name: str, index: int = 0) -> int:
    return plc.regs[name].element(index)


def test_coil_flood_in_auto_is_refused_and_never_trips_the_guard(served) -> None:
    plc, server, c = served
    # every valve coil TRUE before every scan, for longer than the cylinders' on-time limit
    for _ in range(CYL_MAX_ON_SCANS + 50):
        rr = c.write_coils(0, [True] * (NOZZLE_COIL0 + N_NOZZLES))
        assert rr.isError() and rr.exception_code == 2
        rr = c.write_coil(7, True)
        assert rr.isError() and rr.exception_code == 2
        assert c.read_coils(7, count=1).bits[0] is False  # the HMI sees the real output
        plc.scan(1)
    assert plc.mode() == MODE_AUTO and plc.fault() == F_NONE
    assert plc.rt.get("Main.Guard.TripCount") == 0
    assert not any(plc.cylinders()) and not any(plc.nozzles())
    assert not any(plc.rt.get("CylinderValve")) and not any(plc.rt.get("NozzleValve"))
    assert server.stats.refused_writes == 2 * (CYL_MAX_ON_SCANS + 50)


def test_a_commanded_valve_is_not_cut_by_a_client_and_the_gateway_writes_work(served) -> None:
    plc, server, c = served
    # the gateway's writes: lead time (%MD), heartbeat (%MW, FC6), the mailbox (%MW, FC16) and
    # its result (%QW) read in the same request (FC23), as gateway/link.py does
    lead = _holding(plc, "LeadTimeUs", FRONT)
    assert not c.write_registers(lead, [0, 0]).isError()
    assert not c.write_register(_holding(plc, "HeartbeatIn"), 77).isError()
    now = plc.clock_us()
    rec = add(FRONT, 501, now + 20_000, 7)
    words = [1, 1, *rec.words()]
    rr = c.readwrite_registers(
        read_address=_holding(plc, "MbxResult"),
        read_count=3,
        write_address=_holding(plc, "MbxRequest"),
        values=words,
    )
    assert not rr.isError()
    plc.rt.scan(1)  # (plc.scan would beat the heartbeat itself)
    assert plc.read("MbxResult")[:3] == [1, 1, ACCEPTED]
    assert plc.rt.get("HeartbeatIn") == 77
    # the program fires cylinder 7; a client tries to switch it off (and others on) meanwhile
    plc.scan_until(lambda: plc.cylinders()[7], 40)
    on = 1
    while True:
        assert c.write_coil(7, False).exception_code == 2
        assert c.write_coils(0, [True] * N_CYLINDERS).exception_code == 2
        plc.scan(1)
        if not plc.cylinders()[7]:
            break
        on += 1
        assert on <= CYL_MAX_ON_SCANS
    assert on * 1000 == 40_000  # CylExtendDefaultMs: the program's on-time, not the client's
    assert plc.read("ShotCount")[7] == 1 and sum(plc.read("ShotCount")) == 1
    assert plc.mode() == MODE_AUTO and plc.fault() == F_NONE
    assert plc.rt.get("Main.Guard.TripCount") == 0
    # FC6 / FC16 to a %QW output the program writes (StatusWord, MbxResult) are refused too
    assert c.write_register(_holding(plc, "StatusWord"), 0).exception_code == 2
    rr = c.write_registers(_holding(plc, "MbxResult"), [9, 9])
    assert rr.isError() and rr.exception_code == 2
    assert plc.read("MbxResult")[:3] == [1, 1, ACCEPTED]
