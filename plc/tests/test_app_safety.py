"""Safety whatever the PC sends: on-time limit, watchdog, E-stop, machine enable, clock sync, SAFE,
fault latch and acknowledge, and the clock / session echoes the gateway relies on."""

from __future__ import annotations

import pytest

from testkit.appdriver import (
    ACCEPTED,
    CMD_ACK,
    CMD_AUTO,
    CMD_SAFE,
    DUPLICATE,
    F_CLOCK_SYNC,
    F_DISABLED,
    F_ESTOP,
    F_HEARTBEAT,
    F_MAX_ON,
    F_NONE,
    F_SENSOR,
    FRONT,
    MODE_AUTO,
    MODE_SAFE,
    NOT_AUTO,
    REAR,
    SPRAY,
    AppPlc,
    add,
)

SCAN_US = 1000  # TaskIntervalUs
WATCHDOG_US = 500_000  # WatchdogTimeoutMs
CYL_MAX_ON_US = 200_000  # CylMaxOnMs
NOZZLE_MAX_ON_US = 300_000  # NozzleMaxOnMs
SENSOR_TIMEOUT_US = 250_000  # CylSensorTimeoutMs


def _status(plc: AppPlc) -> int:
    return plc.read1("StatusWord")


def _pending_with_nozzle_on(plc: AppPlc) -> None:
    """A nozzle spraying and targets pending in all three lists."""
    now = plc.clock_us()
    res = plc.transact(
        [
            add(SPRAY, 1, now + 5_000, 4, 200),
            add(FRONT, 2, now + 2_000_000, 0),
            add(REAR, 3, now + 2_000_000, 0),
            add(SPRAY, 4, now + 2_000_000, 0, 50),
        ]
    )
    assert res == [ACCEPTED] * 4
    plc.scan_until(lambda: plc.nozzles()[4], 20)


def _assert_safe(plc: AppPlc, fault: int) -> None:
    assert plc.mode() == MODE_SAFE
    assert plc.fault() == fault
    assert not any(plc.cylinders()) and not any(plc.nozzles())
    assert plc.pending() == [0, 0, 0]
    assert _status(plc) & 0x000C == 0x000C  # SAFE and fault latched


def test_starts_in_safe_and_refuses_targets(plc: AppPlc) -> None:
    plc.scan(3)
    assert plc.mode() == MODE_SAFE and plc.fault() == F_NONE
    assert plc.transact([add(FRONT, 1, plc.clock_us() + 100_000, 0)]) == [NOT_AUTO]


def test_status_word_and_echoes(auto: AppPlc) -> None:
    assert _status(auto) == 0x0001 | 0x0020 | 0x0080 | 0x0100  # AUTO, enabled, heartbeat, sync
    assert auto.read1("SessionEcho") == 0x5A5A
    auto.write("ClockEchoRequest", 0x1234)
    auto.scan(1)
    assert auto.read1("ClockEchoReply") == 0x1234
    assert auto.read1("ClockEchoUs") == auto.clock_us()  # latched in the scan that copied it
    latched = auto.clock_us()
    auto.scan(5)
    assert auto.read1("ClockEchoUs") == latched  # same token: not latched again
    auto.write("ClockEchoRequest", 0x1235)
    auto.scan(1)
    assert auto.read1("ClockEchoUs") == auto.clock_us() == latched + 6_000
    assert auto.read1("ScanTimeUs") == 0  # virtual time does not advance inside a scan


def test_max_on_time_of_a_valve(auto: AppPlc) -> None:
    # whatever holds a valve open (here a forced output), the guard trips at the limit
    # (the guard counts from the scan before the one that first reads the valve on)
    start = auto.clock_us()
    auto.rt.force("CylinderValve[7]", True)
    auto.scan_until(lambda: auto.mode() == MODE_SAFE, 300)
    assert auto.clock_us() - start == CYL_MAX_ON_US  # tripped and SAFE in the scan at the limit
    assert auto.fault() == F_MAX_ON
    auto.command(CMD_ACK)
    assert auto.fault() == F_MAX_ON  # still held on: acknowledge refused
    auto.rt.unforce("CylinderValve[7]")
    auto.scan(2)
    assert not auto.cylinders()[7]
    auto.command(CMD_ACK)
    assert auto.fault() == F_NONE and auto.read1("LastFault") == F_MAX_ON
    auto.command(CMD_AUTO)
    assert auto.mode() == MODE_AUTO


def test_nozzle_max_on_time(auto: AppPlc) -> None:
    start = auto.clock_us()
    auto.rt.force("NozzleValve[2]", True)
    auto.scan_until(lambda: auto.fault() == F_MAX_ON, 400)
    assert auto.clock_us() - start == NOZZLE_MAX_ON_US
    auto.rt.unforce("NozzleValve[2]")


def test_nozzle_0_gets_the_nozzle_limit(auto: AppPlc) -> None:
    # nozzle 0 is valve 18, the first after the 18 cylinders: a legal spray of SprayMaxMs (250 ms,
    # above the cylinders' 200 ms limit) on it runs to its end without tripping SAFE
    now = auto.clock_us()
    assert auto.transact([add(SPRAY, 1, now + 10_000, 0, 250)]) == [ACCEPTED]
    auto.scan_until(lambda: auto.nozzles()[0], 50)
    on_at = auto.clock_us()
    auto.scan_until(lambda: not auto.nozzles()[0], 400)
    assert auto.clock_us() - on_at == 250_000
    assert auto.mode() == MODE_AUTO and auto.fault() == F_NONE
    assert auto.counters(SPRAY)["fired"] == 1
    # and a nozzle 0 held open trips at the nozzle limit, not the cylinders' (a few scans off
    # first: the guard restarts the on-time only once it has read the valve off)
    auto.scan(3)
    start = auto.clock_us()
    auto.rt.force("NozzleValve[0]", True)
    auto.scan_until(lambda: auto.fault() == F_MAX_ON, 400)
    assert auto.clock_us() - start == NOZZLE_MAX_ON_US
    auto.rt.unforce("NozzleValve[0]")


def test_heartbeat_watchdog(auto: AppPlc) -> None:
    _pending_with_nozzle_on(auto)
    auto.beat()
    auto.scan(1, heartbeat=False)
    last_change = auto.clock_us()
    auto.scan_until(lambda: auto.mode() == MODE_SAFE, 600, heartbeat=False)
    assert auto.clock_us() - last_change == WATCHDOG_US
    _assert_safe(auto, F_HEARTBEAT)
    assert auto.counters(FRONT)["missed"] == 1 and auto.counters(SPRAY)["missed"] == 1
    # the cleared targets never come back
    assert auto.transact([add(FRONT, 2, auto.clock_us() + 2_000_000, 0)]) == [NOT_AUTO]
    auto.command(CMD_AUTO)
    assert auto.mode() == MODE_SAFE  # fault latched: no AUTO
    auto.command(CMD_ACK)
    auto.command(CMD_AUTO)
    assert auto.mode() == MODE_AUTO
    assert auto.transact([add(FRONT, 2, auto.clock_us() + 2_000_000, 0)]) == [DUPLICATE]


def test_estop(auto: AppPlc) -> None:
    _pending_with_nozzle_on(auto)
    auto.set_input("EStopOk", False)
    auto.scan(1)
    _assert_safe(auto, F_ESTOP)
    assert _status(auto) & 0x0010
    auto.command(CMD_ACK)
    assert auto.fault() == F_ESTOP  # still pressed
    auto.set_input("EStopOk", True)
    auto.command(CMD_AUTO)
    assert auto.mode() == MODE_SAFE  # not acknowledged yet
    auto.command(CMD_ACK)
    assert auto.fault() == F_NONE
    auto.command(CMD_AUTO)
    assert auto.mode() == MODE_AUTO


def test_machine_enable(auto: AppPlc) -> None:
    _pending_with_nozzle_on(auto)
    auto.set_input("MachineEnable", False)
    auto.scan(1)
    _assert_safe(auto, F_DISABLED)


def test_clock_sync_invalid(auto: AppPlc) -> None:
    _pending_with_nozzle_on(auto)
    auto.write("ClockSyncValid", 0)
    auto.scan(1)
    _assert_safe(auto, F_CLOCK_SYNC)
    assert not _status(auto) & 0x0100
    auto.command(CMD_ACK)
    assert auto.fault() == F_CLOCK_SYNC  # acknowledge refused while sync is invalid
    auto.write("ClockSyncValid", 1)
    auto.command(CMD_ACK)
    auto.command(CMD_AUTO)
    assert auto.mode() == MODE_AUTO and auto.fault() == F_NONE


def test_first_fault_is_latched_and_last_fault_kept(auto: AppPlc) -> None:
    auto.write("ClockSyncValid", 0)
    auto.scan(1)
    t_fault = auto.clock_us()
    auto.set_input("EStopOk", False)
    auto.scan(3)
    assert auto.fault() == F_CLOCK_SYNC and auto.read1("LastFaultUs") == t_fault
    assert auto.read1("FaultCount") == 1
    auto.write("ClockSyncValid", 1)
    auto.set_input("EStopOk", True)
    auto.command(CMD_ACK)
    assert auto.fault() == F_NONE and auto.read1("LastFault") == F_CLOCK_SYNC


def test_operator_stop_is_safe_without_fault(auto: AppPlc) -> None:
    _pending_with_nozzle_on(auto)
    auto.command(CMD_SAFE)
    assert auto.mode() == MODE_SAFE and auto.fault() == F_NONE
    assert not any(auto.nozzles()) and auto.pending() == [0, 0, 0]


def test_retracted_sensor_timeout(auto: AppPlc) -> None:
    auto.write("CylSensorMask", 1 << 10)
    auto.set_input("CylRetracted", True, index=10)
    now = auto.clock_us()
    assert auto.transact([add(REAR, 1, now + 10_000, 1)]) == [ACCEPTED]
    auto.scan_until(lambda: auto.cylinders()[10], 20)
    auto.set_input("CylRetracted", False, index=10)  # never comes back
    auto.scan_until(lambda: not auto.cylinders()[10], 100)
    off = auto.clock_us()
    auto.scan_until(lambda: auto.mode() == MODE_SAFE, 400)
    assert auto.clock_us() - off == SENSOR_TIMEOUT_US
    assert auto.fault() == F_SENSOR


@pytest.mark.parametrize("token", [1, 0xFFFF])
def test_clock_echo_any_token(plc: AppPlc, token: int) -> None:
    plc.scan(2)
    plc.write("ClockEchoRequest", token)
    plc.scan(1)
    assert plc.read1("ClockEchoReply") == token
    assert plc.read1("ClockEchoUs") == plc.clock_us()
