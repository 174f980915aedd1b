"""The HMI's view of a unit, its reading of gateway replies, ST enum names and the command line."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from gateway.messages import STATUS_FLAGS, ClockState, StatusMessage, encode
from hmi.__main__ import build_parser, parse_listen, settings_from_args
from hmi.names import (
    DEFAULT_ST_DIR,
    code_name,
    load_enum,
    load_enum_members,
    parse_enum,
    parse_enum_members,
)
from hmi.server import HmiSettings, read_reply
from hmi.state import UnitView
from testkit.hmi_rig import TEST_ST_DIR
from unitconfig import DEFAULT_CONFIG_PATH, ConfigError


class FakeClock:
    def __init__(self) -> None:
        self.t_s = 100.0

    def __call__(self) -> float:
        return self.t_s


def _status(**kw: object) -> bytes:
    base: dict[str, object] = {"unit": "unit1", "t_ns": 1, "connected": True, "plc_restarts": 0}
    base.update(kw)
    return encode(StatusMessage(session=7, **base))  # type: ignore[arg-type]


# --- gateway freshness ---------------------------------------------------------------------


def test_gateway_state_never_live_absent_on_the_hmi_clock() -> None:
    clock = FakeClock()
    view = UnitView("unit1", 9, stale_after_s=2.0, clock=clock)
    assert view.gateway_state() == ("never", None)
    assert view.snapshot()["status"] is None
    assert view.on_status(_status(mode=2))
    clock.t_s += 1.5
    assert view.gateway_state() == ("live", 1.5)
    clock.t_s += 1.0
    state, age = view.gateway_state()
    assert state == "absent" and age == pytest.approx(2.5)
    snap = view.snapshot()
    assert snap["gateway"]["state"] == "absent" and snap["gateway"]["age_s"] == 2.5
    assert snap["status"]["mode"]["name"] == "MANUAL"  # last known values are kept
    assert view.on_status(_status(mode=1))
    assert view.gateway_state() == ("live", 0.0)


def test_flags_come_from_the_status_word_when_the_gateway_sends_no_dict() -> None:
    view = UnitView("unit1", 9)
    word = 1 << STATUS_FLAGS.index("estop_active") | 1 << STATUS_FLAGS.index("safe")
    view.on_status(_status(status_word=word, mode=0))
    flags = view.flags()
    assert flags is not None
    assert {k for k, v in flags.items() if v} == {"estop_active", "safe"}
    view.on_status(_status(status_word=word, flags={"manual": True}))
    flags = view.flags()
    assert flags is not None
    assert {k for k, v in flags.items() if v} == {"manual"}  # the gateway's dict wins


def test_snapshot_names_and_derives_everything_the_page_shows() -> None:
    view = UnitView("unit1", 9, fault_names={1: "FaultWatchdog"})
    clock = ClockState(
        valid=False,
        offset_us=12.5,
        drift_ppm=50.1,
        uncertainty_us=800.0,
        samples=3,
        steps=1,
        reason="uncertainty 800 us above bound 500 us",
    )
    view.on_status(
        _status(
            mode=0,
            fault_code=1,
            pending_count=[1, 2, 3],
            list_counters={"front_stamp": {"accepted": 5, "fired": 4}, "2": {"late": 7}},
            clock=clock,
        )
    )
    snap = view.snapshot()
    assert snap["status"]["mode"] == {"code": 0, "name": "SAFE"}
    assert snap["status"]["fault"] == {
        "latched": True,
        "code": 1,
        "name": "1 FaultWatchdog",
        "text": "",
    }
    assert snap["clock"]["verdict"] == (
        "NOT good enough to fire: uncertainty 800 us above bound 500 us"
    )
    lists = snap["lists"]
    assert [r["name"] for r in lists] == ["front_stamp", "rear_stamp", "spray"]
    assert [r["pending"] for r in lists] == [1, 2, 3]
    assert lists[0]["accepted"] == 5 and lists[0]["fired"] == 4 and lists[0]["late"] is None
    assert lists[2]["late"] == 7  # counters keyed by list index are read too
    cyl = snap["actuators"]["cylinders"]
    assert [(c["rank"], c["lane"]) for c in cyl[8:10]] == [("front", 8), ("rear", 0)]
    assert [n["index"] for n in snap["actuators"]["nozzles"]] == list(range(9))
    # the gateway's status has no coil states or shot counts yet: shown as not reported
    assert snap["actuators"]["reported"] == {"on_off": False, "shots": False}
    assert cyl[0]["on"] is None and cyl[0]["shots"] is None


def test_coils_and_shot_counts_map_to_cylinders_and_nozzles() -> None:
    view = UnitView("unit1", 9)
    shots = [1000 + i for i in range(27)]
    outputs = [i in (8, 9, 26) for i in range(27)]
    view.on_status(_status(shot_count=shots, outputs=outputs))
    act = view.snapshot()["actuators"]
    assert act["reported"] == {"on_off": True, "shots": True}
    on = [(c["rank"], c["lane"]) for c in act["cylinders"] if c["on"]]
    assert on == [("front", 8), ("rear", 0)]
    assert [n["lane"] for n in act["nozzles"] if n["on"]] == [8]
    assert act["cylinders"][17]["shots"] == 1017
    assert act["nozzles"][0]["shots"] == 1018  # nozzle lane 0 is ShotCount[18]
    # a short list (older PLC, partial read) leaves the rest unknown, never shifted
    view.on_status(_status(shot_count=shots[:18], outputs=outputs[:18]))
    act = view.snapshot()["actuators"]
    assert act["cylinders"][17]["shots"] == 1017
    assert act["nozzles"][0]["shots"] is None and act["nozzles"][0]["on"] is None


def test_bad_messages_are_counted_with_their_reason_and_change_nothing() -> None:
    view = UnitView("unit1", 9)
    assert view.on_status(_status(mode=2))
    before = view.status
    assert not view.on_status(b"")
    assert not view.on_status(b"[1, 2]")
    assert not view.on_status(_status(unit="unit2"))
    assert not view.on_fate(b'{"v": 1}')
    assert view.status is before
    assert (view.rejected.status, view.rejected.fates) == (3, 1)
    reasons = [e["reason"] for e in view.rejected.last]
    assert reasons[0].startswith("invalid FateMessage")
    assert "unit 'unit2'" in reasons[1]


def test_constructor_checks_its_arguments() -> None:
    with pytest.raises(ValueError, match="lanes=0"):
        UnitView("unit1", 0)
    with pytest.raises(ValueError, match="stale_after_s=0"):
        UnitView("unit1", 9, stale_after_s=0)
    with pytest.raises(ValueError, match="port=70000"):
        HmiSettings(unit="u", lanes=9, port=70000)
    with pytest.raises(ValueError, match="cmd_timeout_s=-1"):
        HmiSettings(unit="u", lanes=9, cmd_timeout_s=-1)


# --- replies -------------------------------------------------------------------------------

NAMES = {0: "MrNone", 1: "MrAccepted", 2: "MrNotManual", 5: "MrPulseOutOfBounds"}
TEXTS = {2: "PLC not in MANUAL"}


@pytest.mark.parametrize(
    ("command", "reply", "outcome", "reason"),
    [
        (
            "manual",
            {"ok": True, "request_id": 3, "result": 1},
            "accepted",
            "PLC result 1 MrAccepted (request id 3)",
        ),
        (
            "manual",
            {"ok": True, "request_id": 4, "result": 5},
            "refused",
            "PLC result 5 MrPulseOutOfBounds (request id 4)",
        ),
        (
            "manual",
            {"ok": True, "result": 9},
            "answered",
            "PLC result 9: E_ManualResult names not found",
        ),
        (
            "manual",
            {"ok": False, "request_id": 4, "error": "no answer from the PLC"},
            "refused",
            "no answer from the PLC",
        ),
        (
            "manual",
            {"ok": True, "request_id": 3, "result": 2},
            "refused",
            "PLC result 2 MrNotManual: PLC not in MANUAL (request id 3)",
        ),
        ("ack_fault", {"ok": True}, "accepted", ""),
        ("mode", {"ok": False, "error": "PLC not connected"}, "refused", "PLC not connected"),
        ("mode", {}, "refused", "the gateway refused without a reason"),
    ],
)
def test_read_reply(command: str, reply: dict, outcome: str, reason: str) -> None:
    assert read_reply(command, reply, NAMES, TEXTS) == (outcome, reason)


def test_read_reply_accepts_other_naming_styles() -> None:
    for name, outcome in [
        ("MANUAL_ACCEPTED", "accepted"),
        ("Started", "accepted"),
        ("MANUAL_OK", "accepted"),
        ("NOT_ACCEPTED", "refused"),
        ("RefusedMoving", "refused"),
    ]:
        assert read_reply("manual", {"ok": True, "result": 1}, {1: name})[0] == outcome, name


# --- ST enumeration names ------------------------------------------------------------------


def test_parse_enum_reads_values_comments_and_implicit_members() -> None:
    text = (TEST_ST_DIR / "E_ManualResult.st").read_text()
    names = parse_enum(text, "E_ManualResult")
    assert names == {
        0: "MrNone",
        1: "MrAccepted",
        2: "MrNotManual",
        3: "MrMachineMoving",
        4: "MrTargetPending",
        5: "MrPulseOutOfBounds",
        7: "MrBadIndex",
    }
    assert parse_enum(text, "E_Other") is None
    with pytest.raises(ValueError, match=r"x.st: E_X: cannot read enumeration member '1 := A'"):
        parse_enum("TYPE E_X : (A, 1 := A) END_TYPE", "E_X", "x.st")


def test_member_comments_are_kept_as_their_text() -> None:
    text = (TEST_ST_DIR / "E_ManualResult.st").read_text()
    members = parse_enum_members(text, "E_ManualResult")
    assert members is not None
    texts = {m.name: m.text for m in members}
    assert texts["MrNone"] == "no answer yet"
    assert texts["MrTargetPending"] == "refused: targets pending in a list"
    assert texts["MrBadIndex"] == ""
    with pytest.raises(ValueError, match="not closed"):
        parse_enum_members("TYPE E_X : (A, B", "E_X")


def test_the_plc_programs_own_enumerations_read_as_the_hmi_needs() -> None:
    results = load_enum_members("E_ManualResult")
    faults = load_enum_members("E_Fault")
    if not results or not faults:
        pytest.skip(f"E_ManualResult/E_Fault not declared under {DEFAULT_ST_DIR}")
    names = {v: m.name for v, m in results.items()}
    outcomes = {read_reply("manual", {"ok": True, "result": v}, names)[0] for v in names}
    assert outcomes == {"accepted", "refused"}  # the PLC has both kinds of answer
    assert all(m.text for m in faults.values())  # every fault has words for the technician


def test_load_enum_finds_the_type_or_returns_nothing(tmp_path: Path) -> None:
    assert load_enum("E_Fault", TEST_ST_DIR)[2] == "FaultClockSync"
    assert load_enum("E_Fault", tmp_path) == {}
    assert load_enum("E_Fault", tmp_path / "absent") == {}
    (tmp_path / "GVL.st").write_text("TYPE E_Fault : INT (Ok := 0, Bad := 9) END_TYPE")
    assert load_enum("E_Fault", tmp_path) == {0: "Ok", 9: "Bad"}
    assert code_name({9: "Bad"}, 9) == "9 Bad" and code_name({}, 9) == "9"


# --- command line --------------------------------------------------------------------------


def _args(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(list(argv))


def test_settings_from_the_unit_file_and_the_command_line(tmp_path: Path) -> None:
    s = settings_from_args(_args())
    assert (s.unit, s.lanes, s.host, s.port) == ("unit1", 9, "127.0.0.1", 8080)
    assert s.zenoh_connect == ("tcp/127.0.0.1:7447",)  # the gateway's listen endpoint
    assert s.zenoh_listen == ()

    unit_file = tmp_path / "unit.toml"
    unit_file.write_text(
        DEFAULT_CONFIG_PATH.read_text()
        + '\n[hmi]\nlisten = "127.0.0.1:9000"\nstale_after_s = 5.0\nrequest_log = "req.jsonl"\n'
    )
    s = settings_from_args(
        _args("--config", str(unit_file), "--unit", "unit2", "--zenoh-connect", "tcp/127.0.0.1:1")
    )
    assert (s.unit, s.port, s.stale_after_s) == ("unit2", 9000, 5.0)
    assert s.zenoh_connect == ("tcp/127.0.0.1:1",)
    assert s.request_log == Path("req.jsonl")
    s = settings_from_args(_args("--config", str(unit_file), "--listen", "127.0.0.1:0"))
    assert s.port == 0

    unit_file.write_text(DEFAULT_CONFIG_PATH.read_text() + "\n[hmi]\nstale_after = 5.0\n")
    with pytest.raises(ConfigError, match="stale_after"):
        settings_from_args(_args("--config", str(unit_file)))


@pytest.mark.parametrize("text", ["8080", "host:", ":80", "127.0.0.1:99999", "h:x"])
def test_parse_listen_rejects_what_is_not_host_port(text: str) -> None:
    with pytest.raises(ValueError, match="expected HOST:PORT"):
        parse_listen(text)


def test_the_access_keys_of_the_hmi_table(tmp_path: Path) -> None:
    s = settings_from_args(_args())
    assert s.accounts is None and s.audit_log is None and s.allowed_hosts == ()
    assert (s.cmd_limit.burst, s.cmd_limit.rate_per_s) == (10, 2.0)
    assert (s.login_limit.burst, s.login_limit.rate_per_s) == (5, 0.2)
    assert s.login_fail_limit.rate_per_s == pytest.approx(1 / 60)
    assert s.cookie_secure is False

    unit_file = tmp_path / "unit.toml"
    unit_file.write_text(
        DEFAULT_CONFIG_PATH.read_text()
        + "\n[hmi]\n"
        + 'accounts = "acc.toml"\naudit_log = "audit.jsonl"\n'
        + 'allowed_hosts = ["weeder-07.local", "192.168.10.5"]\n'
        + "cmd_rate_per_s = 0.5\ncmd_burst = 3\nlogin_rate_per_s = 0.1\nlogin_burst = 2\n"
        + "login_fail_per_min = 6.0\nlogin_fail_burst = 4\n"
        + "session_idle_s = 60.0\nsession_max_s = 600.0\ncookie_secure = true\n"
    )
    s = settings_from_args(_args("--config", str(unit_file)))
    assert s.accounts == Path("acc.toml") and s.audit_log == Path("audit.jsonl")
    assert s.allowed_hosts == ("weeder-07.local", "192.168.10.5")
    assert (s.cmd_limit.burst, s.cmd_limit.rate_per_s) == (3, 0.5)
    assert (s.login_limit.burst, s.login_limit.rate_per_s) == (2, 0.1)
    assert (s.login_fail_limit.burst, s.login_fail_limit.rate_per_s) == (4, 0.1)
    assert (s.session_idle_s, s.session_max_s, s.cookie_secure) == (60.0, 600.0, True)
    # the command line wins
    s = settings_from_args(
        _args("--config", str(unit_file), "--accounts", "b.toml", "--allow-host", "x.local")
    )
    assert s.accounts == Path("b.toml") and s.allowed_hosts == ("x.local",)

    for bad, key in [
        ("cmd_burst = true", "cmd_burst"),
        ("cmd_burst = 0", "cmd_burst"),
        ("cmd_rate_per_s = 0.0", "cmd_rate_per_s"),
        ('allowed_hosts = "weeder.local"', "allowed_hosts"),
    ]:
        unit_file.write_text(DEFAULT_CONFIG_PATH.read_text() + f"\n[hmi]\n{bad}\n")
        with pytest.raises(ConfigError, match=key):
            settings_from_args(_args("--config", str(unit_file)))
