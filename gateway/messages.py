"""Zenoh messages of the weeder, defined once: the vision sidecar publishes targets with these
models, the gateway validates them on receipt, the HMI reads fates and status.

Every message is a JSON object with a schema version ``v``. Decoding never raises anything but
:class:`MessageError` (a bad message is rejected, counted and logged, never crashes a process).

Key expressions (``<unit>`` is the unit name of the unit configuration):

- ``weeder/<unit>/targets``  vision -> gateway, :class:`TargetMessage`
- ``weeder/<unit>/fates``    gateway -> anyone, :class:`FateMessage`, one or more per target
- ``weeder/<unit>/status``   gateway -> anyone, :class:`StatusMessage`, periodic
- ``weeder/<unit>/cmd/<name>`` queryable of the gateway (HMI commands), see ``COMMANDS``
"""

from __future__ import annotations

import json
import logging
from enum import StrEnum
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

logger = logging.getLogger(__name__)

SCHEMA_VERSION = 1
"""Version of every message below; a receiver rejects any other."""

UDINT_MAX = 2**32 - 1


class MessageError(ValueError):
    """A message that does not decode or validate; the text says which key and what was expected."""


def key_targets(unit: str) -> str:
    return f"weeder/{unit}/targets"


def key_fates(unit: str) -> str:
    return f"weeder/{unit}/fates"


def key_status(unit: str) -> str:
    return f"weeder/{unit}/status"


def key_cmd(unit: str, name: str = "**") -> str:
    return f"weeder/{unit}/cmd/{name}"


class TargetList(StrEnum):
    """The PLC's three target lists (word 1 of a mailbox record is the index in ``LIST_INDEX``)."""

    FRONT_STAMP = "front_stamp"
    REAR_STAMP = "rear_stamp"
    SPRAY = "spray"


LIST_INDEX: dict[TargetList, int] = {
    TargetList.FRONT_STAMP: 0,
    TargetList.REAR_STAMP: 1,
    TargetList.SPRAY: 2,
}


class Action(StrEnum):
    ADD = "add"
    UPDATE = "update"
    CANCEL = "cancel"


class Fate(StrEnum):
    """What became of a target. A fate published with ``final`` answers its message for good;
    for a target in the PLC's list (``accepted``, ``updated``) the PLC's outcome follows: ``fired``,
    ``missed`` or ``cleared`` (see :data:`PLC_OUTCOMES`)."""

    ACCEPTED = "accepted"  # in the PLC's list (PLC result ACCEPTED, or DUPLICATE on a retry)
    UPDATED = "updated"  # PLC applied an UPDATE
    FIRED = "fired"  # the PLC fired it (its outcome ring): final
    MISSED = "missed"  # the PLC could not fire it in time (not AUTO, actuator busy): final
    CANCELLED = "cancelled"  # PLC applied a CANCEL (or the gateway dropped it before sending)
    DUPLICATE = "duplicate"  # same id and content again: ignored, no second entry
    STALE = "stale"  # older sequence than what the gateway already has for this id: ignored
    LATE = "late"  # PLC said the fire time had passed
    FULL = "full"  # PLC list full
    INVALID = "invalid"  # PLC said INVALID
    BUSY = "busy"  # PLC: cylinder of that lane busy at that time
    NOT_AUTO = "not_auto"  # PLC: ADD/UPDATE while it is not in AUTO
    CLEARED = "cleared"  # the PLC went SAFE and cleared its lists: will not fire
    EXPIRED = "expired"  # gateway dropped it: its fire time passed before it could be sent
    RESENT = "resent"  # informational: re-sent after a PLC restart (not final)


PLC_OUTCOMES = frozenset({Fate.FIRED, Fate.MISSED, Fate.CLEARED})
"""How a target the PLC held left its list; at most one of them per target, the last fate of it."""


class TargetMessage(BaseModel):
    """One target as the vision sidecar predicts it (paper Eq. 8).

    ``t_fire_ns`` is on the PC's monotonic clock (``time.monotonic_ns()`` of the vision host, the
    one clock of the PC side); the gateway converts it into the PLC clock. ``seq`` increases with
    every message a publisher sends: for one target id the message with the highest ``seq`` wins,
    an older one arriving late is ignored (fate ``stale``).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)

    v: Literal[1] = Field(default=SCHEMA_VERSION, description="schema version")
    id: int = Field(ge=1, le=UDINT_MAX, description="target id, unique per unit, never reused")
    unit: str = Field(min_length=1, max_length=64, description="unit name (must be the gateway's)")
    list: TargetList = Field(description="PLC target list: the tool")
    lane: int = Field(ge=0, le=255, description="lane 0..lanes-1 (the gateway checks `lanes`)")
    t_fire_ns: int = Field(ge=0, description="fire time, PC monotonic clock, ns")
    duration_ms: int = Field(ge=0, le=65535, description="spray time; ignored by cylinders")
    action: Action = Field(description="add, update (new time/lane of a known id) or cancel")
    x_mm: float = Field(default=0.0, description="position, vehicle frame, at prediction time")
    y_mm: float = Field(default=0.0, description="position, vehicle frame")
    size_mm2: float = Field(default=0.0, ge=0, description="plant area")
    p_weed: float = Field(default=1.0, ge=0, le=1, description="class probability of 'weed'")
    seq: int = Field(ge=0, description="publisher's message sequence; highest wins per id")


class FateMessage(BaseModel):
    """The gateway's report on one target; ``plc_code`` is the PLC's code behind it (0 if none):
    its E_TargetResult for an answer to a mailbox record, its E_TargetOutcome for ``fired``,
    ``missed`` and ``cleared`` read from the PLC's outcome ring."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    v: Literal[1] = Field(default=SCHEMA_VERSION, description="schema version")
    unit: str
    id: int = Field(description="target id")
    seq: int = Field(description="seq of the message this fate answers")
    fate: Fate
    final: bool = Field(
        description="the answer to this message; no other follows unless the target changes or "
        "the PLC restarts, except the PLC's outcome (fired, missed, cleared) of a target in its "
        "list"
    )
    plc_code: int = Field(
        default=0,
        description="PLC E_TargetResult code (answer to a record) or E_TargetOutcome code (fired "
        "1, missed 2, cleared 3, from its outcome ring); 0 when the gateway decided",
    )
    t_ns: int = Field(
        description="PC monotonic clock when the fate was known; for a fate from the PLC's "
        "outcome ring: when it happened on the PLC (its clock converted by clocksync)"
    )
    latency_us: int = Field(default=0, description="from receipt by the gateway to this fate")
    detail: str = Field(default="", description="human-readable reason")


class ClockState(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    valid: bool
    offset_us: float
    drift_ppm: float
    uncertainty_us: float
    samples: int
    steps: int
    reason: str = ""


class StatusMessage(BaseModel):
    """Periodic status of one unit: PLC status words and counters plus the gateway's counters."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    v: Literal[1] = SCHEMA_VERSION
    unit: str
    t_ns: int
    connected: bool
    plc_restarts: int
    session: int
    status_word: int = 0
    flags: dict[str, bool] = {}
    mode: int = 0
    fault_code: int = 0
    scan_time_us: int = 0
    pending_count: list[int] = []
    list_counters: dict[str, dict[str, int]] = {}
    clock: ClockState | None = None
    gateway_counters: dict[str, int] = {}
    shot_count: list[int] = Field(
        default=[], description="PLC ShotCount: cylinders 0..17 (front, rear), nozzles 18..26"
    )
    outputs: list[bool] = Field(
        default=[], description="valve coils now, same order as shot_count (empty: not read)"
    )


STATUS_FLAGS = (
    "auto",
    "manual",
    "safe",
    "fault_latched",
    "estop_active",
    "machine_enabled",
    "machine_stopped",
    "heartbeat_ok",
    "clock_sync_valid",
)
"""Bit n of the PLC's StatusWord is ``STATUS_FLAGS[n]``."""

LIST_COUNTER_NAMES = ("accepted", "updated", "cancelled", "fired", "missed", "late", "rejected")
"""The 7 counters per list in the PLC's ListCounters."""


class ManualCommand(BaseModel):
    """Payload of ``cmd/manual``: a manual valve check the PLC executes and guards."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["pulse_cylinder", "pulse_nozzle", "run_rank"]
    index: int = Field(ge=0, le=255)
    pulse_ms: int = Field(ge=1, le=65535)


class ModeCommand(BaseModel):
    model_config = ConfigDict(extra="forbid")

    mode: Literal["auto", "manual"]


class LeadTimesCommand(BaseModel):
    model_config = ConfigDict(extra="forbid")

    lead_time_us: list[int] = Field(min_length=3, max_length=3)


COMMANDS: dict[str, type[BaseModel] | None] = {
    "manual": ManualCommand,
    "ack_fault": None,
    "mode": ModeCommand,
    "lead_times": LeadTimesCommand,
    "status": None,
}
"""Commands of the queryable ``weeder/<unit>/cmd/<name>``: payload model (None: no payload).
The reply is a JSON object with ``ok`` and, per command, its result (see docs/messages.md)."""


def _describe(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors(include_url=False):
        loc = ".".join(str(p) for p in err["loc"]) or "<message>"
        parts.append(f"{loc}: {err['msg']}")
    return "; ".join(parts)


def decode(model: type[BaseModel], payload: bytes | str) -> Any:
    """Decode and validate one JSON message; raises :class:`MessageError` naming the bad key."""
    try:
        return model.model_validate_json(payload)
    except ValidationError as exc:
        raise MessageError(f"invalid {model.__name__}: {_describe(exc)}") from None


def decode_target(payload: bytes | str) -> TargetMessage:
    return decode(TargetMessage, payload)


def encode(msg: BaseModel) -> bytes:
    return msg.model_dump_json().encode()


def _type_text(prop: dict[str, Any], defs: dict[str, Any]) -> str:
    if "$ref" in prop:
        d = defs[prop["$ref"].rsplit("/", 1)[-1]]
        return " \\| ".join(f"`{v}`" for v in d.get("enum", [])) or d.get("title", "object")
    if "const" in prop:
        return f"`{prop['const']}`"
    if "enum" in prop:
        return " \\| ".join(f"`{v}`" for v in prop["enum"])
    if "anyOf" in prop:
        return " or ".join(_type_text(p, defs) for p in prop["anyOf"])
    t = prop.get("type", "any")
    if t == "array" and "items" in prop:
        return f"list of {_type_text(prop['items'], defs)}"
    rng = []
    if "minimum" in prop:
        rng.append(f">= {prop['minimum']}")
    if "maximum" in prop:
        rng.append(f"<= {prop['maximum']}")
    return t + (f" ({', '.join(rng)})" if rng else "")


def schema_markdown() -> str:
    """The field tables of docs/messages.md, generated from the models (a test compares)."""
    out = []
    for model in (
        TargetMessage,
        FateMessage,
        StatusMessage,
        ClockState,
        ManualCommand,
        ModeCommand,
        LeadTimesCommand,
    ):
        schema = model.model_json_schema()
        defs = schema.get("$defs", {})
        required = set(schema.get("required", []))
        out.append(f"### {model.__name__}\n")
        out.append("| field | type | required | default | meaning |")
        out.append("|---|---|---|---|---|")
        for name, prop in schema["properties"].items():
            default = "" if name in required else f"`{json.dumps(prop.get('default'))}`"
            out.append(
                f"| `{name}` | {_type_text(prop, defs)} | {'yes' if name in required else 'no'} "
                f"| {default} | {prop.get('description', '')} |"
            )
        out.append("")
    out.append("### Fates\n")
    out.append("| fate | meaning |")
    out.append("|---|---|")
    for fate in Fate:
        out.append(f"| `{fate.value}` | {_FATE_TEXT[fate]} |")
    out.append("")
    return "\n".join(out)


_FATE_TEXT = {
    Fate.ACCEPTED: (
        "in the PLC's list (PLC ACCEPTED, or DUPLICATE answering a retried batch or a record "
        "sent again after its batch's answer was lost)"
    ),
    Fate.UPDATED: "the PLC applied an UPDATE (new fire time or lane)",
    Fate.FIRED: "final: the PLC fired it (its shot started at `t_ns`; from the PLC's outcome ring)",
    Fate.MISSED: (
        "final: the PLC could not fire it within its fire tolerance (not in AUTO, actuator still "
        "busy, scan overrun) and dropped it: never fired (from the PLC's outcome ring)"
    ),
    Fate.CANCELLED: "the PLC removed it, or the gateway dropped it before it was sent",
    Fate.DUPLICATE: "the same message again, or an id already used: ignored, no second entry",
    Fate.STALE: "a message older (lower `seq`) than the one the gateway has: ignored",
    Fate.LATE: "the PLC said its fire time had passed",
    Fate.FULL: "the PLC's list was full (nothing overwritten)",
    Fate.INVALID: "the PLC (or the gateway: lane out of range) found it invalid",
    Fate.BUSY: "the cylinder of that lane is busy then: route it to the other rank",
    Fate.NOT_AUTO: "the PLC refused an ADD/UPDATE because it was not in AUTO",
    Fate.CLEARED: (
        "final: the PLC went to SAFE and cleared its lists: the target will not fire (`plc_code` "
        "3: the PLC named it in its outcome ring; 0: the gateway saw SAFE and the ring had "
        "overflowed)"
    ),
    Fate.EXPIRED: "its fire time passed before the gateway could send it (no link, no valid "
    "clock, PLC not in AUTO)",
    Fate.RESENT: "not final: the PLC restarted, the target is sent again (its time is ahead)",
}


def update_doc(path: str) -> None:
    """Rewrite the generated part of docs/messages.md (``python -m gateway.messages PATH``)."""
    from pathlib import Path

    begin = "<!-- BEGIN GENERATED: gateway.messages.schema_markdown() -->\n"
    end = "<!-- END GENERATED -->"
    doc = Path(path)
    text = doc.read_text()
    head, _, rest = text.partition(begin)
    _, _, tail = rest.partition(end)
    doc.write_text(head + begin + schema_markdown() + end + tail)


if __name__ == "__main__":
    import sys

    update_doc(sys.argv[1] if len(sys.argv) > 1 else "docs/messages.md")
