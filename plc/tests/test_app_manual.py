"""MANUAL valve checks: interlocks (mode, machine stopped, nothing pending), bounded pulses,
rank sequences, abort, request / result by request id."""

from __future__ import annotations

from testkit.appdriver import (
    ACCEPTED,
    CMD_AUTO,
    CMD_MANUAL,
    MODE_MANUAL,
    MODE_SAFE,
    MR_ABORTED,
    MR_BUSY,
    MR_DONE,
    MR_INVALID,
    MR_MODE,
    MR_MOVING,
    MR_PENDING,
    MR_RUNNING,
    SPRAY,
    AppPlc,
    add,
)

KIND_CYLINDER, KIND_NOZZLE, KIND_RANK = 1, 2, 3
MAX_PULSE_MS = 150  # ManualMaxPulseMs
RETRACT_MS = 40  # CylRetractDefaultMs
MIN_OFF_MS = 20  # NozzleMinOffDefaultMs


class Manual:
    def __init__(self, plc: AppPlc) -> None:
        self.plc = plc
        self.request_id = 0

    def request(self, kind: int, index: int, pulse_ms: int) -> int:
        self.request_id += 1
        self.plc.write("ManualRequest", [self.request_id, kind, index, pulse_ms])
        self.plc.scan(1)
        return self.request_id

    def result(self) -> tuple[int, int]:
        rid, code = self.plc.read("ManualResult")
        return rid, code


def test_rejected_outside_manual(auto: AppPlc) -> None:
    m = Manual(auto)
    rid = m.request(KIND_CYLINDER, 0, 50)
    assert m.result() == (rid, MR_MODE)
    assert not any(auto.cylinders())


def test_rejected_while_the_machine_moves(plc: AppPlc) -> None:
    plc.start_manual()
    plc.set_input("MachineStopped", False)
    m = Manual(plc)
    rid = m.request(KIND_NOZZLE, 3, 50)
    assert m.result() == (rid, MR_MOVING)
    assert not any(plc.nozzles())


def test_rejected_while_a_target_is_pending(auto: AppPlc) -> None:
    assert auto.transact([add(SPRAY, 1, auto.clock_us() + 2_000_000, 2, 30)]) == [ACCEPTED]
    auto.set_input("MachineStopped", True)
    auto.command(CMD_MANUAL)
    assert auto.mode() == MODE_MANUAL
    m = Manual(auto)
    rid = m.request(KIND_NOZZLE, 2, 50)
    assert m.result() == (rid, MR_PENDING)
    assert not any(auto.nozzles())


def test_invalid_requests(plc: AppPlc) -> None:
    plc.start_manual()
    m = Manual(plc)
    for kind, index, pulse in [
        (KIND_CYLINDER, 18, 50),
        (KIND_NOZZLE, 9, 50),
        (KIND_RANK, 3, 50),
        (7, 0, 50),
        (KIND_CYLINDER, 0, 0),
    ]:
        rid = m.request(kind, index, pulse)
        assert m.result() == (rid, MR_INVALID), (kind, index, pulse)
    assert not any(plc.cylinders()) and not any(plc.nozzles())


def test_pulse_one_cylinder(plc: AppPlc) -> None:
    plc.start_manual()
    m = Manual(plc)
    rid = m.request(KIND_CYLINDER, 12, 30)
    assert m.result() == (rid, MR_RUNNING)
    assert plc.cylinders()[12] and sum(plc.cylinders()) == 1
    on = plc.scan_until(lambda: not plc.cylinders()[12], 100)
    assert on == 30  # scans of 1 ms after the first one
    done = plc.scan_until(lambda: m.result() == (rid, MR_DONE), 100)
    assert done == RETRACT_MS  # done once the cylinder is retracted
    assert plc.read("ShotCount")[12] == 1


def test_pulse_is_bounded(plc: AppPlc) -> None:
    plc.start_manual()
    m = Manual(plc)
    m.request(KIND_NOZZLE, 5, 10_000)
    on = plc.scan_until(lambda: not plc.nozzles()[5], 1000)
    assert on == MAX_PULSE_MS
    assert plc.mode() == MODE_MANUAL  # the pulse bound is below the on-time limit


def test_run_a_rank_in_sequence(plc: AppPlc) -> None:
    plc.start_manual()
    m = Manual(plc)
    rid = m.request(KIND_RANK, 2, 10)
    order = []
    for _ in range(9 * (10 + MIN_OFF_MS) + 20):
        on = [i for i, v in enumerate(plc.nozzles()) if v]
        assert len(on) <= 1  # one at a time
        if on and (not order or order[-1] != on[0]):
            order.append(on[0])
        if m.result() == (rid, MR_DONE):
            break
        plc.scan(1)
    assert order == list(range(9))
    assert m.result() == (rid, MR_DONE)
    assert plc.read("ShotCount")[18:27] == [1] * 9


def test_busy_and_abort(plc: AppPlc) -> None:
    plc.start_manual()
    m = Manual(plc)
    first = m.request(KIND_RANK, 0, 20)
    second = m.request(KIND_CYLINDER, 3, 20)
    assert m.result() == (second, MR_BUSY)
    plc.scan(5)
    assert any(plc.cylinders()[:9])
    plc.set_input("MachineStopped", False)  # the vehicle moves
    plc.scan(1)
    assert m.result() == (first, MR_ABORTED)
    assert not any(plc.cylinders())
    assert plc.mode() == MODE_MANUAL


def test_leaving_manual_aborts(plc: AppPlc) -> None:
    plc.start_manual()
    m = Manual(plc)
    rid = m.request(KIND_NOZZLE, 0, 100)
    assert plc.nozzles()[0]
    plc.set_input("EStopOk", False)
    plc.scan(1)
    assert plc.mode() == MODE_SAFE
    assert not any(plc.nozzles())
    assert m.result() == (rid, MR_ABORTED)


def test_same_request_id_is_not_executed_twice(plc: AppPlc) -> None:
    plc.start_manual()
    m = Manual(plc)
    rid = m.request(KIND_NOZZLE, 1, 10)
    plc.scan(100)
    assert m.result() == (rid, MR_DONE)
    plc.write("ManualRequest", [rid, KIND_NOZZLE, 1, 10])  # rewritten, same id
    plc.scan(50)
    assert plc.read("ShotCount")[18 + 1] == 1


def test_manual_then_auto(plc: AppPlc) -> None:
    plc.start_manual()
    plc.write("ClockSyncValid", 1)
    plc.set_input("MachineStopped", False)
    plc.command(CMD_AUTO)
    assert plc.read1("Mode") == 1
