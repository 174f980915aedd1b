"""The message models: round trips, validation errors that name the key, and docs/messages.md
generated from the models."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gateway import messages as m
from plc import interface as pi

DOC = Path(__file__).resolve().parents[2] / "docs" / "messages.md"


def good() -> dict:
    return {
        "v": 1, "id": 7, "unit": "u", "list": "spray", "lane": 2, "t_fire_ns": 10**12,
        "duration_ms": 20, "action": "add", "x_mm": 1.5, "y_mm": -2, "size_mm2": 30,
        "p_weed": 0.8, "seq": 3,
    }  # fmt: skip


@given(
    tid=st.integers(1, m.UDINT_MAX),
    t=st.integers(0, 2**62),
    lst=st.sampled_from(list(m.TargetList)),
    act=st.sampled_from(list(m.Action)),
    x=st.floats(-1e4, 1e4),
)
def test_round_trip(tid: int, t: int, lst: m.TargetList, act: m.Action, x: float) -> None:
    msg = m.TargetMessage(
        id=tid, unit="u", list=lst, lane=1, t_fire_ns=t, duration_ms=5, action=act, x_mm=x, seq=1
    )
    assert m.decode_target(m.encode(msg)) == msg


def test_json_ints_accepted_for_floats() -> None:
    msg = m.decode_target(json.dumps(good()))
    assert msg.y_mm == -2.0 and msg.list is m.TargetList.SPRAY


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"v": 2}, "v"),
        ({"id": 0}, "id"),
        ({"id": 2**32}, "id"),
        ({"list": "left"}, "list"),
        ({"action": "fire"}, "action"),
        ({"lane": -1}, "lane"),
        ({"t_fire_ns": "soon"}, "t_fire_ns"),
        ({"p_weed": 1.5}, "p_weed"),
        ({"id": 7.5}, "id"),
        ({"extra": 1}, "extra"),
        ({"lane": True}, "lane"),
        ({"lane": 256}, "lane"),
        ({"t_fire_ns": 10**400}, "t_fire_ns"),
        ({"t_fire_ns": 2**63}, "t_fire_ns"),
        ({"t_fire_ns": -1}, "t_fire_ns"),
        ({"t_fire_ns": 1e12}, "t_fire_ns"),
        ({"x_mm": float("nan")}, "x_mm"),
        ({"y_mm": float("inf")}, "y_mm"),
        ({"x_mm": -float("inf")}, "x_mm"),
        ({"x_mm": 1e6}, "x_mm"),
        ({"size_mm2": float("nan")}, "size_mm2"),
        ({"size_mm2": 1e9}, "size_mm2"),
        ({"p_weed": float("nan")}, "p_weed"),
        ({"duration_ms": 2**15}, "duration_ms"),
        ({"duration_ms": False}, "duration_ms"),
        ({"seq": 2**63}, "seq"),
        ({"seq": -1}, "seq"),
        ({"unit": "u" * 65}, "unit"),
        ({"unit": ""}, "unit"),
    ],
)
def test_invalid_fields_named(change: dict, key: str) -> None:
    payload = json.dumps({**good(), **change})
    with pytest.raises(m.MessageError, match=key):
        m.decode_target(payload)
    # every one of them still has a readable id: the gateway answers it with fate invalid
    if "id" not in change:
        ident = m.readable_id(payload)
        assert ident is not None and ident[0] == good()["id"]


def test_limits_are_valid() -> None:
    """The ends of every range decode (and fit the PLC record: id UDINT, time in an int64)."""
    top = {**good(), "id": m.UDINT_MAX, "t_fire_ns": 2**63 - 1, "seq": 2**63 - 1}
    msg = m.decode_target(json.dumps({**top, "duration_ms": 2**15 - 1, "x_mm": -1e5}))
    assert msg.t_fire_ns == 2**63 - 1 and msg.x_mm == -1e5
    assert m.decode_target(json.dumps({**good(), "t_fire_ns": 0, "seq": 0})).t_fire_ns == 0


def test_oversized_payload_and_readable_id() -> None:
    big = json.dumps({**good(), "detail": "x" * m.PAYLOAD_MAX_BYTES})
    with pytest.raises(m.MessageError, match="bytes"):
        m.decode_target(big)
    assert m.readable_id(big) is None
    assert m.readable_id(json.dumps({**good(), "seq": 10**400})) == (7, -1)
    assert m.readable_id(json.dumps({**good(), "lane": "x"})) == (7, 3)
    for junk in (b"", b"[1]", b'{"id": true}', b'{"id": 0}', b'{"id": 4294967296}', b"[" * 50000):
        assert m.readable_id(junk) is None
    with pytest.raises(m.MessageError):
        m.decode_target(b"[" * 50000)


@pytest.mark.parametrize(
    ("model", "payload", "key"),
    [
        (m.LeadTimesCommand, {"lead_time_us": [10**400, 0, 0]}, "lead_time_us"),
        (m.LeadTimesCommand, {"lead_time_us": [2**31, 0, 0]}, "lead_time_us"),
        (m.LeadTimesCommand, {"lead_time_us": [-1, 0, 0]}, "lead_time_us"),
        (m.LeadTimesCommand, {"lead_time_us": [True, 0, 0]}, "lead_time_us"),
        (m.ManualCommand, {"kind": "pulse_nozzle", "index": True, "pulse_ms": 30}, "index"),
        (m.ManualCommand, {"kind": "pulse_nozzle", "index": 1, "pulse_ms": 2.5}, "pulse_ms"),
        (m.ManualCommand, {"kind": "pulse_nozzle", "index": 1, "pulse_ms": 65536}, "pulse_ms"),
        (m.ModeCommand, {"mode": 1}, "mode"),
    ],
)
def test_commands_bounded_and_strict(model: type, payload: dict, key: str) -> None:
    with pytest.raises(m.MessageError, match=key):
        m.decode(model, json.dumps(payload))


def test_fate_and_status_bounded() -> None:
    fate = {"unit": "u", "id": 1, "seq": 0, "fate": "accepted", "final": True, "t_ns": 1}
    m.decode(m.FateMessage, json.dumps(fate))
    for change, key in (
        ({"detail": "x" * (m.TEXT_MAX + 1)}, "detail"),
        ({"t_ns": 2**63}, "t_ns"),
        ({"id": 0}, "id"),
        ({"plc_code": 70000}, "plc_code"),
    ):
        with pytest.raises(m.MessageError, match=key):
            m.decode(m.FateMessage, json.dumps({**fate, **change}))
    clock = {"valid": True, "drift_ppm": 1.0, "uncertainty_us": 5.0, "samples": 1, "steps": 0}
    status = {"unit": "u", "t_ns": 1, "connected": True, "plc_restarts": 0, "session": 1}
    with pytest.raises(m.MessageError, match="offset_us"):
        m.decode(m.StatusMessage, json.dumps({**status, "clock": {**clock, "offset_us": "NaN"}}))
    with pytest.raises(m.MessageError, match="offset_us"):
        m.decode(
            m.StatusMessage, json.dumps({**status, "clock": {**clock, "offset_us": float("nan")}})
        )


def test_missing_and_garbage() -> None:
    d = good()
    del d["t_fire_ns"]
    with pytest.raises(m.MessageError, match="t_fire_ns"):
        m.decode_target(json.dumps(d))
    for junk in (b"", b"\xff\xfe", b"[]", b"null", b"{"):
        with pytest.raises(m.MessageError):
            m.decode_target(junk)


def test_docs_generated_from_models() -> None:
    text = DOC.read_text()
    begin = "<!-- BEGIN GENERATED: gateway.messages.schema_markdown() -->\n"
    inner = text.split(begin, 1)[1].split("<!-- END GENERATED -->", 1)[0]
    assert inner == m.schema_markdown(), "docs/messages.md is stale: regenerate the field tables"
    for key in (m.key_targets("<unit>"), m.key_fates("<unit>"), m.key_status("<unit>")):
        assert f"`{key}`" in text
    for name in m.COMMANDS:
        assert f"| `{name}` |" in text


def test_status_flags_and_list_indices_come_from_the_st() -> None:
    """The status flags' names are part of the message schema: a renamed or reordered StatusBit
    of the ST (through plc.interface) must show here, not silently in every status message."""
    assert m.STATUS_FLAGS == (
        "auto", "manual", "safe", "fault_latched", "estop_active", "machine_enabled",
        "machine_stopped", "heartbeat_ok", "clock_sync_valid",
    )  # fmt: skip
    assert m.LIST_INDEX == {
        m.TargetList.FRONT_STAMP: 0, m.TargetList.REAR_STAMP: 1, m.TargetList.SPRAY: 2
    }  # fmt: skip
    assert len(m.LIST_COUNTER_NAMES) == pi.COUNTERS_PER_LIST
