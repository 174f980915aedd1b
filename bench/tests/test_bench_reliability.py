"""The reliability bench itself: its quick mode runs every kind clean, and it counts what it
exists to count (a handler that raises, a PLC that answers an internal error, a loader that
raises something other than ConfigError, a frame that breaks the resync)."""

from __future__ import annotations

import pytest

from bench import bench_reliability as br
from bench import fuzz_hmi

#: In the suite an input counts as hung only past this (s): the bench's 1 s (HANG_S) is a
#: measurement of wall time on the machine it runs on, and under CI's load a slow but finished
#: input passed it (ST loads of 1.0-2.2 s, the same on the commit before); a real hang (a loop
#: that never ends) still fails here.
SUITE_HANG_S = 30.0


@pytest.fixture(scope="module")
def quick() -> list[br.Tally]:
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(br, "HANG_S", SUITE_HANG_S)
        mp.setattr(fuzz_hmi, "HANG_S", SUITE_HANG_S)
        return br.run_fuzz(br.N_QUICK, seed=7)


def test_quick_run_is_clean(quick: list[br.Tally]) -> None:
    assert [t.kind for t in quick] == [
        "targets", "commands", "modbus", "unit files", "ST sources", "HMI requests"
    ]  # fmt: skip
    for t in quick:
        assert t.inputs == br.N_QUICK, t.kind
        assert (t.crashes, t.hangs, t.failures) == (0, 0, []), t.kind
        assert 0 < t.rejected < t.inputs, t.kind  # both refused and accepted inputs were tried
    targets, _, modbus, units, st, hmi = quick
    assert hmi.extra["unauthorised_state_changes"] == 0 and hmi.extra["commands_forwarded"] > 0
    assert hmi.extra["statuses"].get("200", 0) > 0
    assert targets.extra["gateway_running"] and targets.extra["plc_records"] > 0
    assert modbus.extra["framing_errors"] > 0 and modbus.extra["resync_violations"] == 0
    assert modbus.extra["plc_state"] == "RUN"
    assert units.extra["loaded"] > 0 and units.extra["unclear_errors"] == 0
    assert st.extra["loaded"] > 0 and st.extra["unclear_errors"] == 0


def test_a_handler_that_raises_is_counted_a_crash(monkeypatch: pytest.MonkeyPatch) -> None:
    import asyncio

    from gateway.core import Gateway

    def broken(self: Gateway, payload: bytes) -> None:
        if len(payload) % 2:
            raise KeyError("bug")

    monkeypatch.setattr(Gateway, "_take_payload", broken)
    targets, commands = asyncio.run(br._fuzz_gateway(50, 5, seed=3))
    assert targets.crashes > 0 and targets.failures
    assert commands.crashes == 0


def test_an_internal_error_of_the_plc_is_counted_a_crash(monkeypatch: pytest.MonkeyPatch) -> None:
    from plc.runtime.modbus_pdu import PduHandler

    def broken(self: PduHandler, pdu: bytes) -> bytes:
        raise IndexError("bug")

    monkeypatch.setattr(PduHandler, "_read_holding", broken)
    t = br._fuzz_modbus(50, seed=3)
    assert t.crashes > 0  # every probe is an FC3


def test_a_lost_probe_is_a_resync_violation(monkeypatch: pytest.MonkeyPatch) -> None:
    # a server that swallows everything behind a bad frame
    from plc.runtime import modbus_server

    monkeypatch.setattr(modbus_server, "_plausible_header_at", lambda buf, pos, end: end)
    t = br._fuzz_modbus(100, seed=3)
    assert t.extra["resync_violations"] > 0


def test_a_loader_exception_is_a_crash_and_a_vague_error_is_counted(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from unitconfig import loader
    from unitconfig.errors import ConfigError

    calls = [0]
    real = loader.parse_unit_config

    def flaky(text: str, source: object = None) -> object:
        calls[0] += 1
        if calls[0] % 3 == 0:
            raise TypeError("bug")
        if calls[0] % 3 == 1:
            raise ConfigError(["something is wrong"])
        return real(text, source)  # type: ignore[arg-type]

    monkeypatch.setattr(loader, "parse_unit_config", flaky)
    t = br._fuzz_unit_files(30, seed=3)
    assert t.crashes == 10 and t.extra["unclear_errors"] >= 10


def test_fault_injection_quick_run_is_clean() -> None:
    r = br.run_faults(3, 3, seed=5)
    assert (r.kills, r.restarts) == (3, 3)
    assert r.future_at_fault > 0 and r.answered_after == r.future_at_fault, r.lost_detail
    assert r.fired > 0 and r.fired_twice == [] and r.over_limit == 0
    assert r.max_on_ms["NozzleValve"] <= r.limit_ms["NozzleValve"]
    assert r.without_final == []


def test_fault_injection_counts_what_a_kill_loses_without_a_journal() -> None:
    r = br.run_faults(2, 0, seed=5, journal=False)
    assert r.lost and r.answered_after < r.future_at_fault


def test_an_st_loader_exception_is_a_crash_and_a_diagnostic_without_line_is_counted(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import plc.runtime
    from plc.runtime.diagnostics import CheckError, Diagnostic

    calls = [0]
    real = plc.runtime.load

    def flaky(*a: object, **kw: object) -> object:
        calls[0] += 1
        if calls[0] % 3 == 0:
            raise IndexError("bug in the checker")
        if calls[0] % 3 == 1:
            raise CheckError([Diagnostic("<somewhere>", 0, 0, "error", "wrong")])
        return real(*a, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(plc.runtime, "load", flaky)
    t = br._fuzz_st_sources(30, seed=3)
    assert t.crashes == 10 and t.extra["unclear_errors"] == 10


def test_an_hmi_handler_that_raises_is_a_crash(monkeypatch: pytest.MonkeyPatch) -> None:
    from bench import fuzz_hmi
    from hmi.server import HmiServer

    async def broken(self: HmiServer, request: object) -> object:
        raise KeyError("bug")

    monkeypatch.setattr(HmiServer, "_state", broken)
    t = fuzz_hmi.run(300, seed=3)
    assert t.crashes > 0 and any("500" in f or "logged" in f for f in t.failures)


def test_an_hmi_that_skips_the_csrf_check_is_counted(monkeypatch: pytest.MonkeyPatch) -> None:
    from bench import fuzz_hmi
    from hmi import server

    monkeypatch.setattr(server, "csrf_ok", lambda session, header: True)
    t = fuzz_hmi.run(600, seed=3)
    assert t.extra["unauthorised_state_changes"] > 0


def test_link_drops_and_clock_steps_quick_run() -> None:
    r = br.run_faults(0, 0, seed=5, drops=3, steps=3)
    assert (r.drops, r.steps, r.kills, r.restarts) == (3, 3, 0, 0)
    assert len(r.step_sizes_us) == 3 and all(
        br.STEP_US[0] <= abs(x) <= br.STEP_US[1] for x in r.step_sizes_us
    )
    assert set(r.answered_by_kind) == {"drop", "step"}
    assert r.future_at_fault > 0 and r.answered_after == r.future_at_fault, r.lost_detail
    assert r.fired > 0 and r.fired_twice == [] and r.over_limit == 0
    assert len(r.fire_errors_ms) == r.fired  # every shot timed against its fire time
    assert sum(r.late.values()) + sum(r.early.values()) == sum(
        abs(e) > br.LATE_MS for e in r.fire_errors_ms
    )
