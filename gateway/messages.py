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
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from plc.interface import LIST_COUNTERS, ListIndex, StatusBit

logger = logging.getLogger(__name__)

SCHEMA_VERSION = 1
"""Version of every message below; a receiver rejects any other."""

UDINT_MAX = 2**32 - 1
"""Largest target id: the PLC's record holds it in a UDINT (2 registers)."""
INT64_MAX = 2**63 - 1
"""Largest time in ns, ``seq`` and counter: every integer of a message fits a signed 64-bit
integer (the PLC's LINT, any JSON reader's int64)."""
INT64_MIN = -(2**63)
INT_MAX = 2**15 - 1
"""The PLC reads a record's duration word as an INT."""
DINT_MAX = 2**31 - 1
WORD_MAX = 2**16 - 1
POSITION_MM_MAX = 100_000.0
"""|x_mm|, |y_mm| of a target: 100 m around the vehicle (the machine is a few metres long)."""
AREA_MM2_MAX = 1e8
"""``size_mm2`` of a target: at most 100 m^2."""
TEXT_MAX = 1000
"""Longest free text of a message (``detail``, ``reason``)."""
NAME_MAX = 64
"""Longest unit name or dictionary key of a message."""
PAYLOAD_MAX_BYTES = 65536
"""Longest payload :func:`decode` parses; a target message is about 300 bytes."""

Int64 = Annotated[int, Field(ge=INT64_MIN, le=INT64_MAX)]
Count = Annotated[int, Field(ge=0, le=INT64_MAX)]
Name = Annotated[str, Field(max_length=NAME_MAX)]

_MESSAGE = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
"""Every message model: unknown keys refused, NaN and Infinity refused for every float."""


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


LIST_INDEX: dict[TargetList, int] = {TargetList(i.name.lower()): int(i) for i in ListIndex}
"""The PLC's index of each list (GVL_Param ``ListIndex*``, through ``plc.interface``)."""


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

    model_config = ConfigDict(**_MESSAGE, strict=True)

    v: Literal[1] = Field(default=SCHEMA_VERSION, description="schema version")
    id: int = Field(ge=1, le=UDINT_MAX, description="target id, unique per unit, never reused")
    unit: str = Field(
        min_length=1, max_length=NAME_MAX, description="unit name (must be the gateway's)"
    )
    list: TargetList = Field(description="PLC target list: the tool")
    lane: int = Field(ge=0, le=255, description="lane 0..lanes-1 (the gateway checks `lanes`)")
    t_fire_ns: int = Field(ge=0, le=INT64_MAX, description="fire time, PC monotonic clock, ns")
    duration_ms: int = Field(
        ge=0, le=INT_MAX, description="spray time (the PLC: 1..SprayMaxMs); ignored by cylinders"
    )
    action: Action = Field(description="add, update (new time/lane of a known id) or cancel")
    x_mm: float = Field(
        default=0.0,
        ge=-POSITION_MM_MAX,
        le=POSITION_MM_MAX,
        description="position, vehicle frame, at prediction time",
    )
    y_mm: float = Field(
        default=0.0, ge=-POSITION_MM_MAX, le=POSITION_MM_MAX, description="position, vehicle frame"
    )
    size_mm2: float = Field(default=0.0, ge=0, le=AREA_MM2_MAX, description="plant area")
    p_weed: float = Field(default=1.0, ge=0, le=1, description="class probability of 'weed'")
    seq: int = Field(
        ge=0, le=INT64_MAX, description="publisher's message sequence; highest wins per id"
    )


class FateMessage(BaseModel):
    """The gateway's report on one target; ``plc_code`` is the PLC's code behind it (0 if none):
    its E_TargetResult for an answer to a mailbox record, its E_TargetOutcome for ``fired``,
    ``missed`` and ``cleared`` read from the PLC's outcome ring."""

    model_config = _MESSAGE

    v: Literal[1] = Field(default=SCHEMA_VERSION, description="schema version")
    unit: Name
    id: int = Field(ge=1, le=UDINT_MAX, description="target id")
    seq: int = Field(
        ge=-1,
        le=INT64_MAX,
        description="seq of the message this fate answers; -1: a message rejected as invalid "
        "whose seq was not readable",
    )
    fate: Fate
    final: bool = Field(
        description="the answer to this message; no other follows unless the target changes or "
        "the PLC restarts, except the PLC's outcome (fired, missed, cleared) of a target in its "
        "list"
    )
    plc_code: int = Field(
        default=0,
        ge=0,
        le=WORD_MAX,
        description="PLC E_TargetResult code (answer to a record) or E_TargetOutcome code (fired "
        "1, missed 2, cleared 3, from its outcome ring); 0 when the gateway decided",
    )
    t_ns: Int64 = Field(
        description="PC monotonic clock when the fate was known; for a fate from the PLC's "
        "outcome ring: when it happened on the PLC (its clock converted by clocksync)"
    )
    latency_us: Count = Field(default=0, description="from receipt by the gateway to this fate")
    detail: str = Field(default="", max_length=TEXT_MAX, description="human-readable reason")


class ClockState(BaseModel):
    model_config = _MESSAGE

    valid: bool
    offset_us: float
    drift_ppm: float
    uncertainty_us: float
    samples: Count
    steps: Count
    reason: str = Field(default="", max_length=TEXT_MAX)


class StatusMessage(BaseModel):
    """Periodic status of one unit: PLC status words and counters plus the gateway's counters."""

    model_config = _MESSAGE

    v: Literal[1] = SCHEMA_VERSION
    unit: Name
    t_ns: Int64
    connected: bool
    plc_restarts: Count
    session: int = Field(ge=0, le=WORD_MAX)
    status_word: int = Field(default=0, ge=0, le=WORD_MAX)
    flags: dict[Name, bool] = Field(default={}, max_length=64)
    mode: int = Field(default=0, ge=0, le=WORD_MAX)
    fault_code: int = Field(default=0, ge=0, le=WORD_MAX)
    scan_time_us: Int64 = 0
    pending_count: list[Int64] = Field(default=[], max_length=64)
    list_counters: dict[Name, dict[Name, Int64]] = Field(default={}, max_length=64)
    clock: ClockState | None = None
    gateway_counters: dict[Name, Int64] = Field(default={}, max_length=256)
    shot_count: list[Int64] = Field(
        default=[],
        max_length=256,
        description="PLC ShotCount: cylinders 0..17 (front, rear), nozzles 18..26",
    )
    outputs: list[bool] = Field(
        default=[],
        max_length=256,
        description="valve coils now, same order as shot_count (empty: not read)",
    )


STATUS_FLAGS = tuple(b.name.lower() for b in sorted(StatusBit, key=int))
"""Bit n of the PLC's StatusWord is ``STATUS_FLAGS[n]`` (GVL_Param ``StatusBit*``, through
``plc.interface``: ``auto``, ``manual``, ``safe``, ``fault_latched``, ``estop_active``,
``machine_enabled``, ``machine_stopped``, ``heartbeat_ok``, ``clock_sync_valid``)."""

LIST_COUNTER_NAMES = LIST_COUNTERS
"""The counters per list in the PLC's ListCounters, in register order (``plc.interface``)."""


_COMMAND = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)
"""Command payloads: unknown keys refused, no bool for a number, no NaN or Infinity."""


class ManualCommand(BaseModel):
    """Payload of ``cmd/manual``: a manual valve check the PLC executes and guards."""

    model_config = _COMMAND

    kind: Literal["pulse_cylinder", "pulse_nozzle", "run_rank"]
    index: int = Field(ge=0, le=255)
    pulse_ms: int = Field(ge=1, le=WORD_MAX)


class ModeCommand(BaseModel):
    model_config = _COMMAND

    mode: Literal["auto", "manual"]


class LeadTimesCommand(BaseModel):
    model_config = _COMMAND

    lead_time_us: list[Annotated[int, Field(ge=0, le=DINT_MAX)]] = Field(
        min_length=3, max_length=3, description="per list, us (a DINT; the PLC clamps it)"
    )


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
    """Decode and validate one JSON message; raises :class:`MessageError` naming the bad key
    (also for a payload longer than :data:`PAYLOAD_MAX_BYTES`)."""
    if len(payload) > PAYLOAD_MAX_BYTES:
        raise MessageError(
            f"invalid {model.__name__}: {len(payload)} bytes, more than {PAYLOAD_MAX_BYTES}"
        )
    try:
        return model.model_validate_json(payload)
    except ValidationError as exc:
        raise MessageError(f"invalid {model.__name__}: {_describe(exc)}") from None
    except (ValueError, RecursionError) as exc:  # never expected from pydantic-core: still one
        raise MessageError(f"invalid {model.__name__}: {exc}") from None


def readable_id(payload: bytes | str) -> tuple[int, int] | None:
    """``(id, seq)`` of a message that failed validation, when its ``id`` can be read (an
    integer 1..UDINT_MAX of a JSON object); ``seq`` is -1 unless it is an integer in range.
    Best effort, never raises: the gateway answers such a message with fate ``invalid``."""
    if len(payload) > PAYLOAD_MAX_BYTES:
        return None
    try:
        obj = json.loads(payload)
    except (ValueError, RecursionError):
        return None
    if not isinstance(obj, dict):
        return None
    tid, seq = obj.get("id"), obj.get("seq")
    if type(tid) is not int or not 1 <= tid <= UDINT_MAX:
        return None
    return tid, seq if type(seq) is int and 0 <= seq <= INT64_MAX else -1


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
        n = f"{prop.get('minItems', 0)}..{prop['maxItems']} " if "maxItems" in prop else ""
        return f"list of {n}{_type_text(prop['items'], defs)}"
    rng = ["finite"] if t == "number" else []
    if "minimum" in prop:
        rng.append(f">= {prop['minimum']}")
    if "maximum" in prop:
        rng.append(f"<= {prop['maximum']}")
    if "minLength" in prop:
        rng.append(f">= {prop['minLength']} chars")
    if "maxLength" in prop:
        rng.append(f"<= {prop['maxLength']} chars")
    if "maxProperties" in prop:
        rng.append(f"<= {prop['maxProperties']} keys")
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
        "final: the target will not fire (again). `plc_code` 3: the PLC went to SAFE and cleared "
        "it from its list (its outcome ring says so). `plc_code` 0, the gateway's reading, "
        "`detail` says which: the PLC went to SAFE and the ring had overflowed (not fired); or "
        "its outcome cannot be known, because the PLC restarted after its fire time or its fire "
        "time passed while no gateway ran and the ring no longer held it (it may have fired "
        "then)"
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
