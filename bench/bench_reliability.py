"""Reliability figures of #12: fuzzed inputs of each kind, and faults injected, counted.

Kinds (each driven in this process, seeded, so a run can be repeated exactly):

- **targets**: target messages into the gateway's receive path (``Gateway._on_payload``, what the
  Zenoh callback calls), with the gateway running against a fake PLC over the in-process Modbus
  transport: values chosen from the schema's own bounds (each bound, one past it, wrong types,
  NaN / Infinity / 1e309 / 10**400 as JSON tokens, oversized strings, unknown and missing keys),
  valid messages among them, and random JSON, truncated, bit-flipped and random bytes.
- **commands**: HMI command payloads into ``Gateway.command`` (what the queryable runs), the same
  kinds of values from each command's model, unknown command names, random JSON and bytes.
- **modbus**: Modbus TCP frames into the soft PLC's own TCP framing (``_TcpConnection`` on a
  stand-in transport) and its PDU handler, the real application loaded and scanned between
  frames: random bytes, random headers, and mutated valid requests of every function code. Each
  fuzzed frame is followed by valid probe requests on the same connection: a probe beyond the
  documented resync (one false frame of at most 260 bytes behind the bad one) must be answered.
- **unit files**: mutated copies of ``config/unit.toml`` (lines dropped, duplicated, values
  replaced by other types and out-of-range values, keys renamed, bytes flipped) parsed by
  ``unitconfig.loader.parse_unit_config`` (what ``load_unit_config`` runs on the file's text)
  and, when that succeeds, ``GatewayConfig.from_unit_config``:
  every error must be a ``ConfigError`` whose every line names the file and a key (or says TOML
  syntax error with its line).

- **HMI requests**: raw HTTP requests against the HMI server on 127.0.0.1 with the fake gateway
  of its tests behind it (:mod:`bench.fuzz_hmi` says what is sent and what is counted, among it
  any state change without a valid session and CSRF token).

Counted per kind: inputs, rejected cleanly, crashes (an exception escaping the handler, one the
handler caught as a bug: ``handler_errors``, the soft PLC's internal-error answer, or the running
gateway / PLC task ending), hangs (one input taking longer than :data:`HANG_S` of wall time, as
measured here; each such input is timed once more after the run: ``hangs_on_recheck``), and
the slowest input.

Faults (:func:`run_faults`, on virtual time): 100 gateway kills and 100 soft PLC power cycles in
random order during one pass of the real ST application and the real gateway (with its journal),
targets from a synthetic publisher; truth from the PLC (its outcome ring read after every scan,
the coil trace). Then a second pass with 100 Modbus link drops (every request between gateway
and PLC fails for U(:data:`DROP_S`), then the link is back) and 100 steps of the PLC clock
(:data:`STEP_US`, forward or back). Counted: the targets ahead of their fire time at a fault that
got a fate after it, the targets fired more than once, fired late or early (more than
:data:`LATE_MS` from the nearest fire time published for them), the valve on-times above the
PLC's limits (``CylMaxOnMs``, ``NozzleMaxOnMs``). docs/testing.md and docs/reliability.md say
more.

    python -m bench reliability                            # everything (about 40 min)
    python -m bench.bench_reliability --parts faults       # only the fault injection (2 passes)
    python -m bench.bench_reliability --parts links        # only link drops and clock steps
    python -m bench.bench_reliability --parts st           # only one fuzzed kind (see FUZZ_KINDS)
    python -m bench.bench_reliability --quick              # small counts: a test of the bench
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import math
import random
import re
import struct
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

REPO = Path(__file__).resolve().parent.parent
COMMAND = ".venv/bin/python -m bench reliability"

N_FULL = 100_000
"""Inputs of each kind in a full run."""
N_QUICK = 300
HANG_S = 1.0
"""One input taking longer than this (wall time, measured) is a hang."""
HANG_US = 200_000
"""The soft PLC's scan watchdog for fuzzed ST programs, us: an endless loop the mutation made
(or the corpus's own watchdog case) faults the program well before an input counts as a hang."""

UNIT = "fuzz"


@dataclass
class Tally:
    """What one kind of fuzzed input did."""

    kind: str
    inputs: int = 0
    rejected: int = 0  # refused cleanly (an error answer, a fate ``invalid``, a ConfigError)
    crashes: int = 0
    hangs: int = 0
    slowest_s: float = 0.0
    slowest_input: str = ""
    times: list[float] = field(default_factory=list, repr=False)
    failures: list[str] = field(default_factory=list)  # the first few crashes / violations
    extra: dict[str, Any] = field(default_factory=dict)

    def timed(self, dt: float, what: bytes | str) -> None:
        self.inputs += 1
        self.times.append(dt)
        if dt > self.slowest_s:
            self.slowest_s = dt
            text = what if isinstance(what, str) else repr(what)
            self.slowest_input = text[:80]
        if dt > HANG_S:
            self.hangs += 1
            self.fail(f"hang {dt:.3f} s: {what!r:.120}")

    def fail(self, text: str) -> None:
        if len(self.failures) < 5:
            self.failures.append(text)
            log.error("%s: %s", self.kind, text)


# ---------------------------------------------------------------------------------- JSON values
class Raw(str):
    """A JSON token written as is (NaN, Infinity, 1e309, a 400-digit integer)."""


def dump(obj: Any) -> str:
    """JSON text of ``obj`` with :class:`Raw` tokens as written (json.dumps cannot)."""
    if isinstance(obj, Raw):
        return str(obj)
    if isinstance(obj, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))}: {dump(v)}" for k, v in obj.items()) + "}"
    if isinstance(obj, list):
        return "[" + ", ".join(dump(v) for v in obj) + "]"
    return json.dumps(obj)


ODD_VALUES: list[Any] = [
    None, True, False, 0, -1, 1, 2**31, 2**32, 2**63 - 1, 2**63, -(2**63) - 1, Raw("1" + "0" * 400),
    Raw("NaN"), Raw("Infinity"), Raw("-Infinity"), Raw("1e309"), Raw("-1e309"), 1e-320, -0.0, 0.5,
    "", "x", "1", "\u0000", "\ud7ff\U0001f331", "a" * 70, "b" * 1001, [], [1, 2, 3], {}, {"a": 1},
]  # fmt: skip
"""Values of every JSON type and the classic edge cases, tried in any field."""


def schema_values(prop: dict[str, Any], defs: dict[str, Any]) -> list[Any]:
    """Edge values of one JSON-schema property: its bounds, one past them, its enum members."""
    if "$ref" in prop:
        prop = defs[prop["$ref"].rsplit("/", 1)[-1]]
    if "anyOf" in prop:
        return [v for p in prop["anyOf"] for v in schema_values(p, defs)]
    out: list[Any] = []
    if "const" in prop:
        out += [prop["const"], prop["const"] + 1 if isinstance(prop["const"], int) else "x"]
    if "enum" in prop:
        out += list(prop["enum"]) + [str(prop["enum"][0]).upper(), ""]
    t = prop.get("type")
    lo, hi = prop.get("minimum"), prop.get("maximum")
    if t == "integer":
        for b in (lo, hi):
            if b is not None:
                out += [int(b), int(b) - 1, int(b) + 1]
        out += [float(lo) if lo is not None else 1.0, str(hi if hi is not None else 1)]
    elif t == "number":
        for b in (lo, hi):
            if b is not None:
                out += [float(b), math.nextafter(float(b), -math.inf), math.nextafter(b, math.inf)]
        out += [Raw("NaN"), Raw("Infinity"), Raw("-Infinity"), Raw("1e309")]
    elif t == "string":
        n = prop.get("maxLength", 100)
        out += ["", "u" * n, "u" * (n + 1), "\u00e9" * n]
    elif t == "boolean":
        out += [True, False, 0, 1, "true"]
    elif t == "array":
        n = prop.get("maxItems", 4)
        out += [[], [0] * n, [0] * (n + 1), [None]]
    return out


def random_json(rng: random.Random, depth: int = 0) -> Any:
    r = rng.random()
    if depth > 3 or r < 0.4:
        return rng.choice(ODD_VALUES)
    if r < 0.7:
        return [random_json(rng, depth + 1) for _ in range(rng.randrange(4))]
    return {rng.choice(["id", "v", "seq", "k", ""]): random_json(rng, depth + 1) for _ in range(3)}


def mangle(rng: random.Random, text: bytes) -> bytes:
    """A byte-level mutation of ``text``: truncated, bytes flipped, inserted or deleted."""
    b = bytearray(text)
    kind = rng.randrange(4)
    if kind == 0 and b:
        return bytes(b[: rng.randrange(len(b))])
    for _ in range(rng.randint(1, 4)):
        if not b:
            break
        i = rng.randrange(len(b))
        if kind == 1:
            b[i] ^= 1 << rng.randrange(8)
        elif kind == 2:
            b[i:i] = bytes([rng.randrange(256)])
        else:
            del b[i]
    return bytes(b)


class ModelFuzzer:
    """Payloads for one pydantic model: valid ones, schema edge values, structure and bytes."""

    def __init__(self, model: Any, valid: dict[str, Any], rng: random.Random) -> None:
        schema = model.model_json_schema()
        self.defs = schema.get("$defs", {})
        self.props: dict[str, Any] = schema.get("properties", {})
        self.edges = {k: schema_values(p, self.defs) for k, p in self.props.items()}
        self.valid = valid
        self.rng = rng

    def payload(self) -> tuple[bytes, bool]:
        """``(payload, built valid)``: about one in five is a valid message."""
        rng = self.rng
        msg = dict(self.valid)
        r = rng.random()
        if r < 0.2:
            return dump(msg).encode(), True
        if r < 0.65:  # one to three fields from the schema's edges or any odd value
            for key in rng.sample(list(self.props), k=min(len(self.props), rng.randint(1, 3))):
                pool = self.edges[key] if rng.random() < 0.7 and self.edges[key] else ODD_VALUES
                msg[key] = rng.choice(pool)
            return dump(msg).encode(), False
        if r < 0.75:  # keys missing, unknown, duplicated
            keys = list(msg)
            for key in rng.sample(keys, k=rng.randint(1, max(1, len(keys) // 2))):
                if rng.random() < 0.5:
                    del msg[key]
            if rng.random() < 0.5:
                msg[rng.choice(["extra", "ID", "id ", "__proto__"])] = 1
            text = dump(msg)
            if rng.random() < 0.5 and text.endswith("}") and len(text) > 2:
                key = rng.choice(list(self.props))
                text = text[:-1] + f', "{key}": {dump(rng.choice(ODD_VALUES))}}}'
            return text.encode(), False
        if r < 0.85:
            return mangle(rng, dump(msg).encode()), False
        if r < 0.93:
            return dump(random_json(rng)).encode(), False
        if r < 0.96:
            return bytes(rng.randrange(256) for _ in range(rng.randrange(200))), False
        big = rng.randrange(3)
        if big == 0:
            return b"[" * 100_000 + b"]" * 100_000, False  # deep nesting, oversized
        if big == 1:
            return ("[" * 5000 + "]" * 5000).encode(), False  # deep, within the size limit
        return dump({**msg, "x": "z" * 70_000}).encode(), False


# ---------------------------------------------------------------------------------- gateway
class _Handler:
    """The fake PLC's Modbus application layer for the in-process transport."""

    def __init__(self, plc: Any) -> None:
        self.handle = plc._pdu


async def _fuzz_gateway(n_targets: int, n_commands: int, seed: int) -> tuple[Tally, Tally]:
    from gateway import messages as m
    from gateway.config import ClockSyncSection, GatewayConfig, GatewaySection
    from gateway.core import Gateway
    from plclink.link import LinkError, ModbusTarget
    from sim.inproc_bus import InprocBus
    from testkit.fake_plc import FakePlc

    rng = random.Random(seed)
    plc = FakePlc()
    scans = asyncio.create_task(plc._scan_loop(), name="fake PLC")
    cfg = GatewayConfig(
        unit=UNIT,
        modbus=ModbusTarget(kind="inproc", handler=_Handler(plc), latency_s=100e-6),
        gateway=GatewaySection(),
        clocksync=ClockSyncSection(period_ms=20.0),
    )
    bus = InprocBus(latency_s=0.0)
    gw = Gateway(cfg, bus, pmap=plc.map, rng=random.Random(seed))
    fates: list[bytes] = []
    bus.declare_subscriber(m.key_fates(UNIT), lambda s: fates.append(s.payload.to_bytes()))
    task = asyncio.create_task(gw.run(), name="gateway")
    deadline = time.monotonic() + 20
    while not (gw.ready.is_set() and gw.clock_estimate().valid):
        if task.done() or time.monotonic() > deadline:
            raise RuntimeError(f"gateway did not start: {task}")
        await asyncio.sleep(0.01)
    lanes = cfg.gateway.lanes

    def valid_target() -> dict[str, Any]:
        return {
            "v": 1,
            "id": rng.randint(1, m.UDINT_MAX),
            "unit": UNIT,
            "list": rng.choice([x.value for x in m.TargetList]),
            "lane": rng.randrange(lanes),
            "t_fire_ns": time.monotonic_ns() + rng.randint(-(10**9), 3 * 10**9),
            "duration_ms": rng.randint(1, 200),
            "action": rng.choice(["add", "add", "update", "cancel"]),
            "x_mm": rng.uniform(-500, 500),
            "y_mm": rng.uniform(-500, 500),
            "size_mm2": rng.uniform(0, 5000),
            "p_weed": rng.random(),
            "seq": rng.randint(0, 10**6),
        }

    targets = Tally("targets")
    fz = ModelFuzzer(m.TargetMessage, valid_target(), rng)
    base_errors = gw.counters.handler_errors
    for i in range(n_targets):
        fz.valid = valid_target()
        payload, _ = fz.payload()
        rejected = gw.counters.rejected
        errors = gw.counters.handler_errors
        t0 = time.perf_counter()
        try:
            gw._on_payload(payload)
        except Exception as exc:  # escaped the handler: a crash
            targets.crashes += 1
            targets.fail(f"{type(exc).__name__}: {exc} for {payload!r:.120}")
        targets.timed(time.perf_counter() - t0, payload)
        if gw.counters.handler_errors != errors:
            targets.crashes += 1
            targets.fail(f"handler error for {payload!r:.120}")
        targets.rejected += gw.counters.rejected != rejected
        if i % 100 == 99:
            await asyncio.sleep(0)  # the gateway's tasks run: batches, results, fates
            if task.done():
                break
    await asyncio.sleep(0.2)
    targets.extra = {
        "fates": len(fates),
        "handler_errors": gw.counters.handler_errors - base_errors,
        "plc_records": len(plc.stats.results),
        "gateway_running": not task.done(),
    }

    commands = Tally("commands")
    fuzzers = {
        "manual": ModelFuzzer(m.ManualCommand, {"kind": "pulse_nozzle", "index": 1, "pulse_ms": 5}, rng),
        "mode": ModelFuzzer(m.ModeCommand, {"mode": "auto"}, rng),
        "lead_times": ModelFuzzer(m.LeadTimesCommand, {"lead_time_us": [0, 0, 0]}, rng),
    }  # fmt: skip
    names = [*m.COMMANDS, "", "x", "status/../mode", "manual " * 10]
    for _ in range(n_commands):
        name = rng.choice(names)
        if name in fuzzers:
            payload, ok = fuzzers[name].payload()
            if ok and name == "mode" and rng.random() < 0.9:
                payload = b'{"mode": "manual", "x": 1}'  # a valid mode command pulses for 3 scans
        elif name == "ack_fault" and rng.random() < 0.9:
            name = "ack_fault/x"
            payload = b""
        else:
            payload = dump(random_json(rng)).encode() if rng.random() < 0.5 else b""
        t0 = time.perf_counter()
        try:
            reply = await asyncio.wait_for(gw.command(name, payload), 2 * HANG_S)
            if not isinstance(reply, dict) or "ok" not in reply:
                commands.crashes += 1
                commands.fail(f"reply {reply!r:.120} to {name} {payload!r:.80}")
            elif not reply["ok"]:
                commands.rejected += 1
        except (ValueError, LinkError):  # answered {"ok": false} by the queryable
            commands.rejected += 1
        except TimeoutError:
            commands.hangs += 1
            commands.fail(f"no reply to {name} {payload!r:.80}")
        except Exception as exc:
            commands.crashes += 1
            commands.fail(f"{type(exc).__name__}: {exc} for {name} {payload!r:.80}")
        commands.timed(time.perf_counter() - t0, f"{name} {payload!r}")
        if task.done():
            break
    for t in (targets, commands):
        if task.done():
            t.crashes += 1
            t.fail(
                f"the gateway ended: {task.exception() if not task.cancelled() else 'cancelled'}"
            )
    commands.extra = {"gateway_running": not task.done()}
    gw.stop()
    await asyncio.wait([task], timeout=5)
    scans.cancel()
    bus.close()
    return targets, commands


# ---------------------------------------------------------------------------------- Modbus
class _Transport:
    """What ``_TcpConnection`` needs of an asyncio transport; collects what it writes."""

    def __init__(self) -> None:
        self.out = bytearray()
        self.aborted = False

    def get_extra_info(self, name: str, default: Any = None) -> Any:
        return ("127.0.0.1", 0) if name == "peername" else default

    def set_write_buffer_limits(self, high: int, low: int) -> None:
        pass

    def get_write_buffer_size(self) -> int:
        return 0

    def write(self, data: bytes) -> None:
        self.out += data

    def pause_reading(self) -> None:
        pass

    def resume_reading(self) -> None:
        pass

    def abort(self) -> None:
        self.aborted = True


MBAP = struct.Struct(">HHHB")
PROBE_TID = 0xF000
PROBES = 30  # 30 x 12 bytes: beyond the 260 bytes a false frame may take
RESYNC_BYTES = 260
"""docs/softplc.md: a bad frame costs at most one false frame, at most 260 bytes."""


def _valid_pdu(rng: random.Random) -> bytes:
    fc = rng.choice([1, 2, 3, 4, 5, 6, 15, 16, 22, 23])
    a = rng.choice([0, 1, 100, 1023, 1024, 1100, 2047, rng.randrange(65536)])
    if fc in (1, 2):
        return struct.pack(">BHH", fc, a, rng.randint(1, 2000))
    if fc in (3, 4):
        return struct.pack(">BHH", fc, a, rng.randint(1, 125))
    if fc == 5:
        return struct.pack(">BHH", fc, a, rng.choice([0, 0xFF00]))
    if fc == 6:
        return struct.pack(">BHH", fc, a, rng.randrange(65536))
    if fc == 15:
        n = rng.randint(1, 200)
        nb = (n + 7) // 8
        return struct.pack(">BHHB", fc, a, n, nb) + rng.randbytes(nb)
    if fc == 16:
        n = rng.randint(1, 123)
        return struct.pack(">BHHB", fc, a, n, 2 * n) + rng.randbytes(2 * n)
    if fc == 22:
        return struct.pack(">BHHH", fc, a, rng.randrange(65536), rng.randrange(65536))
    n = rng.randint(1, 121)
    return struct.pack(">BHHHHB", fc, a, rng.randint(1, 125), a, n, 2 * n) + rng.randbytes(2 * n)


def _fuzz_frame(rng: random.Random) -> bytes:
    r = rng.random()
    if r < 0.3:  # random bytes
        return rng.randbytes(rng.randint(1, 300))
    pdu = _valid_pdu(rng)
    if r < 0.7:  # a mutated valid request, its header consistent
        pdu = mangle(rng, pdu) or b"\x00"
        return MBAP.pack(rng.randrange(65536), 0, len(pdu) + 1, rng.randrange(256)) + pdu
    frame = bytearray(MBAP.pack(rng.randrange(65536), 0, len(pdu) + 1, 1) + pdu)
    if r < 0.85:  # a header that lies: protocol id, length
        field_ = rng.randrange(3)
        if field_ == 0:
            frame[2:4] = rng.randbytes(2)
        else:
            frame[4:6] = struct.pack(">H", rng.choice([0, 1, 255, 256, 65535, rng.randrange(300)]))
        return bytes(frame)
    return mangle(rng, bytes(frame))  # anything flipped


def _fuzz_modbus(n: int, seed: int) -> Tally:
    from plc.runtime.modbus_pdu import PduHandler, ServerStats
    from plc.runtime.modbus_server import TcpLimits, _TcpConnection, _TcpConnections
    from testkit.appdriver import load_app

    rng = random.Random(seed)
    rt = load_app().rt

    stats = ServerStats()
    handler = PduHandler(rt, stats)
    conns = _TcpConnections(handler, TcpLimits(idle_timeout_s=0), stats)
    tally = Tally("modbus")
    probes = b"".join(
        MBAP.pack(PROBE_TID + i, 0, 6, 1) + struct.pack(">BHH", 3, 0, 1) for i in range(PROBES)
    )
    worst_loss = 0
    exceptions = 0
    for i in range(n):
        frame = _fuzz_frame(rng)
        data = frame + probes
        conn = _TcpConnection(conns)
        tr = _Transport()
        conn.connection_made(tr)  # type: ignore[arg-type]
        errors = stats.errors
        exc_before = stats.exceptions
        t0 = time.perf_counter()
        try:
            pos = 0
            while pos < len(data) and not tr.aborted:
                buf = conn.get_buffer(-1)
                k = min(len(buf), len(data) - pos, rng.choice([7, 64, 4096]))
                buf[:k] = data[pos : pos + k]
                pos += k
                conn.buffer_updated(k)
        except Exception as exc:
            tally.crashes += 1
            tally.fail(f"{type(exc).__name__}: {exc} for {frame!r:.120}")
        tally.timed(time.perf_counter() - t0, frame)
        conn.connection_lost(None)
        if stats.errors != errors:
            tally.crashes += 1
            tally.fail(f"internal error answered for {frame!r:.120}")
        if tr.aborted:
            tally.crashes += 1
            tally.fail(f"connection closed by {frame!r:.120}")
        # the answers: which probes came back (a probe is FC3 of one register, tid PROBE_TID+k)
        answered = set()
        out, p = tr.out, 0
        while p + 7 <= len(out):
            tid, _, length, _ = MBAP.unpack_from(out, p)
            if tid >= PROBE_TID and out[p + 7] == 3:
                answered.add(tid - PROBE_TID)
            p += 6 + length
        lost = [k for k in range(PROBES) if k not in answered]
        loss = 12 * (max(lost) + 1) if lost else 0
        worst_loss = max(worst_loss, loss)
        if loss > RESYNC_BYTES + 12:  # a probe lying wholly beyond one false frame was lost
            tally.fail(f"probes lost up to {loss} bytes behind {frame!r:.120}")
            tally.extra["resync_violations"] = tally.extra.get("resync_violations", 0) + 1
        answered_frame = len(out) > 0 and MBAP.unpack_from(out, 0)[0] < PROBE_TID
        tally.rejected += stats.exceptions != exc_before or not answered_frame
        exceptions += stats.exceptions - exc_before
        if i % 200 == 199:
            try:
                rt.scan()
            except Exception as exc:
                tally.crashes += 1
                tally.fail(f"scan after the frames raised {type(exc).__name__}: {exc}")
            if rt.state != "RUN":
                tally.crashes += 1
                tally.fail(f"soft PLC left RUN: {rt.state} {rt.fault}")
                break
    tally.extra.update(
        {
            "framing_errors": stats.framing_errors,
            "exception_answers": exceptions,
            "worst_probe_loss_bytes": worst_loss,
            "resync_violations": tally.extra.get("resync_violations", 0),
            "plc_state": str(rt.state),
        }
    )
    return tally


# ---------------------------------------------------------------------------------- unit files
_VALUE = re.compile(r"^(\s*[A-Za-z_][\w.-]*\s*=\s*)(.*)$")
TOML_VALUES = [
    "true", "false", "0", "-1", "1e400", "nan", "inf", "-inf", '""', '"x"', "[]", "{}", "[1, 2]",
    "99999999999999999999", "1979-05-27", "0.0", "-0.0", '"1"', "1_000", "0x10", "[[]]", "{a = 1}",
]  # fmt: skip
LINE_OK = re.compile(r"^(?P<file>[^:]+)(:\d+)?: (TOML syntax error: .+|[\w.\[\]-]+: .+)$")


def _mutate_toml(rng: random.Random, lines: list[str]) -> str:
    out = list(lines)
    for _ in range(rng.randint(1, 3)):
        if not out:
            break
        i = rng.randrange(len(out))
        r = rng.random()
        mv = _VALUE.match(out[i])
        if r < 0.45 and mv:  # a value replaced
            out[i] = mv.group(1) + rng.choice(TOML_VALUES)
        elif r < 0.55 and mv:  # a number nudged, scaled or negated
            try:
                v = float(mv.group(2).split("#")[0])
                out[i] = mv.group(1) + repr(rng.choice([-v, v * 1000, v + 1, v / 1000]))
            except ValueError:
                out[i] = mv.group(1) + rng.choice(TOML_VALUES)
        elif r < 0.65:
            del out[i]
        elif r < 0.72:
            out.insert(i, out[i])
        elif r < 0.8 and mv:  # a key renamed
            out[i] = "x" + out[i].lstrip()
        elif r < 0.87:
            out.insert(i, rng.choice(["[extra]", "[unit]", "[[tools]]", "k = 1", "= 1", "[a"]))
        else:
            out[i] = mangle(rng, out[i].encode()).decode("utf-8", "replace")
    return "\n".join(out) + "\n"


def _fuzz_unit_files(n: int, seed: int) -> Tally:
    from gateway.config import GatewayConfig
    from unitconfig.errors import ConfigError
    from unitconfig.loader import parse_unit_config

    rng = random.Random(seed)
    lines = (REPO / "config" / "unit.toml").read_text(encoding="utf-8").splitlines()
    tally = Tally("unit files")
    loaded = 0
    # what load_unit_config does after reading the file (writing 100,000 files costs more
    # than parsing them, and says nothing about the parser)
    path = Path(tempfile.gettempdir()) / "fuzz" / "unit.toml"
    for _ in range(n):
        text = _mutate_toml(rng, lines)
        t0 = time.perf_counter()
        try:
            cfg = parse_unit_config(text, path)
            GatewayConfig.from_unit_config(cfg)
            loaded += 1
        except ConfigError as exc:
            tally.rejected += 1
            bad = [p for p in exc.problems if "\n" in p or not _names_file_and_key(p, path)]
            if bad or not exc.problems:
                tally.extra["unclear_errors"] = tally.extra.get("unclear_errors", 0) + 1
                tally.fail(f"error not naming file and key: {bad or exc.problems!r:.200}")
        except Exception as exc:  # a traceback in a process: a crash
            tally.crashes += 1
            tally.fail(f"{type(exc).__name__}: {exc!s:.120}")
        tally.timed(time.perf_counter() - t0, "unit file")
    tally.extra.setdefault("unclear_errors", 0)
    tally.extra["loaded"] = loaded
    return tally


#: Tokens put into ST sources: keywords, operators, literals at their limits, typed literals.
_ST_TOKENS = (
    "IF", "THEN", "END_IF", "FOR", "TO", "BY", "DO", "END_FOR", "WHILE", "END_WHILE", "CASE",
    "OF", "END_CASE", "VAR", "END_VAR", "PROGRAM", "END_PROGRAM", "FUNCTION_BLOCK", ":=", ";",
    "(", ")", "[", "]", "..", ",", "+", "-", "*", "/", "MOD", "**", "AND", "OR", "XOR", "NOT",
    "32767", "-32768", "2147483648", "16#FFFF_FFFF", "1.0E309", "T#-1ms", "T#99999d", "LT#1ns",
    "REAL#1", "INT#70000", "'", '"', "(*", "*)", "//", "{", "}", "%QX0.0", "%MW99999", "ARRAY",
    "ARRAY[0..-1] OF INT", "STRING[0]", "TON", "CTU_DINT", "x.y.z", "1..2", "E_M#Nope",
)  # fmt: skip


def _mutate_st(rng: random.Random, text: str) -> str:
    """One to three edits of an ST source: lines dropped, doubled or swapped, a token put in,
    a token taken out, or bytes mangled."""
    lines = text.splitlines()
    for _ in range(rng.randint(1, 3)):
        if not lines:
            lines = [""]
        i = rng.randrange(len(lines))
        op = rng.randrange(6)
        if op == 0:
            del lines[i]
        elif op == 1:
            lines.insert(i, lines[i])
        elif op == 2:
            j = rng.randrange(len(lines))
            lines[i], lines[j] = lines[j], lines[i]
        elif op == 3:
            words = lines[i].split(" ")
            words.insert(rng.randrange(len(words) + 1), rng.choice(_ST_TOKENS))
            lines[i] = " ".join(words)
        elif op == 4:
            words = lines[i].split(" ")
            if len(words) > 1:
                del words[rng.randrange(len(words))]
            lines[i] = " ".join(words)
        else:
            lines[i] = mangle(rng, lines[i].encode()).decode("utf-8", "replace")
    return "\n".join(lines) + "\n"


def _fuzz_st_sources(n: int, seed: int) -> Tally:
    """Mutated ST programs (the soft PLC's corpus) through ``plc.runtime.load`` (parser, checker,
    compiler): each loads, or is refused with diagnostics that name the file and a line; any
    other exception is a crash. A program that loads runs one scan."""
    from plc.runtime import load
    from plc.runtime.diagnostics import CheckError

    rng = random.Random(seed)
    corpus = sorted((REPO / "plc" / "runtime" / "tests" / "corpus").glob("*.st"))
    texts = [(p.name, p.read_text(encoding="utf-8")) for p in corpus]
    tally = Tally("ST sources")
    loaded = 0
    slow: list[tuple[str, str]] = []
    for _ in range(n):
        name, text = rng.choice(texts)
        src = _mutate_st(rng, text)
        t0 = time.perf_counter()
        try:
            rt = load(sources={name: src}, watchdog_us=HANG_US)
        except CheckError as exc:
            tally.rejected += 1
            errors = [d for d in exc.diagnostics if d.severity == "error"]
            if not errors or any(d.file != name or d.line < 1 for d in errors):
                tally.extra["unclear_errors"] = tally.extra.get("unclear_errors", 0) + 1
                tally.fail(f"diagnostic without file and line: {errors[:2]!r:.200}")
        except RecursionError as exc:  # a nesting too deep for the parser: still a crash
            tally.crashes += 1
            tally.fail(f"RecursionError: {exc!s:.120}")
        except Exception as exc:  # a traceback out of `softplc check`: a crash
            tally.crashes += 1
            tally.fail(f"{type(exc).__name__}: {exc!s:.160} in {src[:200]!r}")
        else:
            loaded += 1
            try:
                rt.scan(1)
            except Exception as exc:  # a program fault is the runtime's state, not an exception
                tally.crashes += 1
                tally.fail(f"scan: {type(exc).__name__}: {exc!s:.160}")
        dt = time.perf_counter() - t0
        tally.timed(dt, src[:80])
        if dt > HANG_S:
            slow.append((name, src))
    tally.extra.setdefault("unclear_errors", 0)
    tally.extra["loaded"] = loaded
    tally.extra["hangs_on_recheck"] = sum(
        _st_load_s(load, name, src) > HANG_S for name, src in slow
    )
    return tally


def _st_load_s(load: Any, name: str, src: str) -> float:
    """Wall time of one more load and scan of a source that took over HANG_S in the run: on a
    machine shared with other work a slow input may be the machine's, not the input's."""
    t0 = time.perf_counter()
    try:
        load(sources={name: src}, watchdog_us=HANG_US).scan(1)
    except Exception:  # noqa: BLE001 - only its time is asked here; the run counted the rest
        pass
    return time.perf_counter() - t0


def _names_file_and_key(problem: str, path: Path) -> bool:
    mt = LINE_OK.match(problem)
    return mt is not None and mt.group("file") == str(path)


# ---------------------------------------------------------------------------------- faults
N_KILLS = 100
N_RESTARTS = 100
KILL_DOWN_S = (0.05, 0.4)
"""A killed gateway is restarted after U(50 ms, 400 ms) (a supervisor's RestartSec; the PLC's
heartbeat watchdog, 500 ms, trips only when the new gateway's first heartbeat comes later)."""
FAULT_GAP_S = (0.6, 1.2)
"""Virtual time between two faults."""
TARGET_EVERY_S = (0.005, 0.03)
"""A new target every U(5, 30) ms: 60 targets/s (a weedy row at 1 m/s)."""


N_DROPS = 100
N_STEPS = 100
DROP_S = (0.05, 1.5)
"""A dropped Modbus link is restored after U(50 ms, 1.5 s): shorter and longer than the PLC's
heartbeat watchdog (500 ms)."""
STEP_US = (3_000, 3_000_000)
"""A PLC clock step: forward or backward, its size log-uniform in 3 ms - 3 s (beyond the
estimator's ``step_us``, 2 ms: smaller steps are drift to it)."""
LATE_MS = 5.0
"""A target fired more than this after (before) its fire time is counted late (early). The PLC
fires in the first scan at or after its time, less the valve's lead time (0 here): a few ms."""


class LinkDropped(ConnectionResetError):
    """What a request meets while the bench holds the Modbus link dropped."""


class _PlcSwitch:
    """The soft PLC's Modbus application layer, whichever life of it is running; ``dropped``:
    the link between gateway and PLC is down (every request fails, nothing reaches the PLC)."""

    def __init__(self, handler: Any) -> None:
        self.current = handler
        self.dropped = False

    def handle(self, pdu: bytes) -> bytes:
        if self.dropped:
            raise LinkDropped("Modbus link dropped")
        return self.current.handle(pdu)


@dataclass
class FaultRun:
    kills: int = 0
    restarts: int = 0
    drops: int = 0
    steps: int = 0
    step_sizes_us: list[int] = field(default_factory=list)
    targets: int = 0  # ids published
    future_at_fault: int = 0  # (fault, id) pairs: a target ahead of its fire time at a fault
    answered_after: int = 0  # of those: a fate published for the id after the fault
    lost: list[int] = field(default_factory=list)  # ids of the pairs never answered afterwards
    lost_detail: list[str] = field(default_factory=list)
    fired_twice: list[int] = field(default_factory=list)
    fired: int = 0  # targets fired once (the PLC's outcome ring, read every scan)
    fired_reported: int = 0
    without_final: list[int] = field(default_factory=list)  # no final fate by the end
    dropped_no_gateway: int = 0  # messages published while no gateway ran
    dropped_ids: int = 0  # targets with such a message (not counted among the pairs)
    unknown_outcome: int = 0  # final fates "outcome not known" (ring overwritten in a downtime)
    restart_window: int = 0  # final fates "PLC restarted after its fire time" (not known)
    max_on_ms: dict[str, float] = field(default_factory=dict)
    limit_ms: dict[str, float] = field(default_factory=dict)
    over_limit: int = 0
    shots: int = 0  # valve switch-ons in the coil trace
    auto_selects: int = 0  # times the operator found the PLC out of AUTO (SAFE) and re-selected
    fire_errors_ms: list[float] = field(default_factory=list)  # fired minus nearest fire time
    late: dict[str, int] = field(default_factory=dict)  # by the last fault before the fire
    early: dict[str, int] = field(default_factory=dict)
    late_detail: list[str] = field(default_factory=list)
    answered_by_kind: dict[str, list[int]] = field(default_factory=dict)  # kind: [answered, of]
    gateway_counters: dict[str, int] = field(default_factory=dict)
    virtual_s: float = 0.0
    wall_s: float = 0.0


async def _fault_loop(  # noqa: C901
    kills: int,
    restarts: int,
    seed: int,
    keep_image: bool = False,
    journal: bool = True,
    drops: int = 0,
    steps: int = 0,
) -> FaultRun:
    import dataclasses

    from demo.closed_loop import FIELD_FORCES, ST_SOURCES
    from gateway import messages as m
    from gateway.config import GatewayConfig
    from gateway.core import Gateway
    from gateway.outcomes import OC_FIRED, OutcomeReader
    from plclink.pc_clock import now_ns
    from sim.inproc_bus import InprocBus
    from sim.virtual_plc import VirtualSoftPlc
    from unitconfig import load_unit_config

    rng = random.Random(seed)
    ucfg = load_unit_config()
    unit = ucfg.unit.name
    plc = VirtualSoftPlc(ST_SOURCES, clock_offset_us=7_000_000, clock_drift_ppm=40.0,
                         forces=FIELD_FORCES)  # fmt: skip
    rt = plc.rt
    switch = _PlcSwitch(plc.handler)
    gw_cfg = GatewayConfig.from_unit_config(ucfg)
    tmp = tempfile.TemporaryDirectory()
    gw_cfg = dataclasses.replace(
        gw_cfg,
        modbus=dataclasses.replace(plc.target(150e-6), handler=switch),
        gateway=gw_cfg.gateway.model_copy(
            update={"journal": str(Path(tmp.name) / "gateway.journal") if journal else ""}
        ),
    )
    run = FaultRun()
    limits = {
        "CylinderValve": float(rt.get("CylMaxOnMs")),
        "NozzleValve": float(rt.get("NozzleMaxOnMs")),
    }
    run.limit_ms = dict(limits)
    # truth: every outcome the PLC writes to its ring, read after every scan
    ring = plc.handler  # FC3 of the ring through the PLC's own handler
    from plclink.plcmap import PlcMap

    pmap = PlcMap.from_st(gw_cfg.st_paths())
    ring_reg = pmap["OutcomeRing"]
    reader = OutcomeReader((ring_reg.length - 3) // 8)
    fires: dict[int, int] = {}
    seen: set[tuple[int, int, int, int]] = set()

    restarted = [False]  # the reader starts again with the first scan of a new PLC life
    fire_times: dict[int, list[int]] = {}  # every fire time published per id, PC ns
    last_fault: list[tuple[int, str]] = [(0, "none")]

    def read_ring() -> None:
        if restarted[0]:
            restarted[0] = False
            reader.reset()
        body = ring.handle(struct.pack(">BHH", 3, ring_reg.address, ring_reg.length))
        words = struct.unpack(f">{ring_reg.length}H", body[2:])
        for o in reader.take(words):
            entry = (o.code, o.list_index, o.target_id, o.plc_us)
            if o.code == OC_FIRED and entry not in seen:  # an entry read twice is one shot
                seen.add(entry)
                fires[o.target_id] = fires.get(o.target_id, 0) + 1
                # when it fired on the PC clock: now (this scan) less the PLC clock's advance
                # since the stamp (the same PLC life and clock: the ring is read every scan)
                t_fired = now_ns() - (rt.plc_clock_us() - o.plc_us) * 1000
                wanted = fire_times.get(o.target_id)
                if not wanted:
                    continue
                err_ms = min((t_fired - t for t in wanted), key=abs) / 1e6
                run.fire_errors_ms.append(err_ms)
                if abs(err_ms) > LATE_MS:
                    kind = last_fault[0][1]
                    box = run.late if err_ms > 0 else run.early
                    box[kind] = box.get(kind, 0) + 1
                    if len(run.late_detail) < 10:
                        run.late_detail.append(
                            f"id {o.target_id} {err_ms:+.1f} ms, "
                            f"{(t_fired - last_fault[0][0]) / 1e6:.0f} ms after a {kind}"
                        )

    rt.after_scan.append(read_ring)
    on_since: dict[str, int] = {}

    def on_times() -> None:  # the coil trace: the longest on-time per kind of valve
        while plc.transitions:
            tr = plc.transitions.pop(0)
            name, t = str(tr["name"]), int(tr["t_mono_ns"])
            if tr["value"]:
                on_since[name] = t
                run.shots += 1
            elif name in on_since:
                kind = name.split("[")[0]
                ms = (t - on_since.pop(name)) / 1e6
                run.max_on_ms[kind] = max(run.max_on_ms.get(kind, 0.0), ms)
                if ms > limits.get(kind, 0.0):
                    run.over_limit += 1

    rt.after_scan.append(on_times)
    bus = InprocBus(latency_s=100e-6)
    fates: list[tuple[int, m.FateMessage]] = []
    pub = bus.declare_publisher(m.key_targets(unit))

    async def scan_plc() -> None:
        interval = plc.interval_ns
        k, t0 = 0, now_ns()
        while True:
            if rt.state != "RUN":
                raise RuntimeError(f"soft PLC in {rt.state}: {rt.fault}")
            rt.scan()
            k += 1
            await asyncio.sleep((t0 + k * interval - now_ns()) / 1e9)

    gw_box: list[Gateway | None] = [None]
    gw_tasks: list[asyncio.Task[None]] = []
    counters: dict[str, int] = {}

    def start_gateway() -> None:
        gw = Gateway(gw_cfg, bus, pmap=pmap, rng=random.Random(rng.randrange(2**32)))
        gw_box[0] = gw
        gw_tasks.append(asyncio.create_task(gw.run(), name="gateway"))

    def add_counters(gw: Gateway) -> None:
        for k, v in gw.counters.as_dict().items():
            counters[k] = counters.get(k, 0) + v

    async def operator() -> None:  # the technician: acknowledge and select AUTO when needed
        while True:
            await asyncio.sleep(0.1)
            gw = gw_box[0]
            if gw is None or not gw.ready.is_set() or not gw.clock_estimate().valid:
                continue
            if gw.plc_mode != 1:
                run.auto_selects += 1
                try:
                    await gw.command("ack_fault", b"")
                    await gw.command("mode", b'{"mode": "auto"}')
                except Exception as exc:  # noqa: BLE001 - a link lost meanwhile: next round
                    log.debug("operator: %s", exc)

    sent: dict[int, m.TargetMessage] = {}  # latest message per id
    next_id = [1]

    published_ns: dict[int, int] = {}
    dropped: set[int] = set()  # ids with a message published while no gateway ran

    def publish(msg: m.TargetMessage) -> None:
        sent[msg.id] = msg
        fire_times.setdefault(msg.id, []).append(msg.t_fire_ns)
        actions[(msg.id, msg.seq)] = msg.action
        published_ns[msg.id] = now_ns()
        if gw_box[0] is None:
            run.dropped_no_gateway += 1
            dropped.add(msg.id)
        pub.put(m.encode(msg))

    async def publisher(until_ns: int) -> None:
        seq = 0
        lists = [x for x in m.TargetList]
        while now_ns() < until_ns:
            await asyncio.sleep(rng.uniform(*TARGET_EVERY_S))
            now = now_ns()
            seq += 1
            r = rng.random()
            pending = [t for t in sent.values()
                       if t.action != m.Action.CANCEL and t.t_fire_ns > now + 50_000_000]  # fmt: skip
            if r < 0.15 and pending:  # re-planned: a new fire time
                old = rng.choice(pending)
                publish(old.model_copy(update={"seq": seq, "action": m.Action.UPDATE,
                        "t_fire_ns": old.t_fire_ns + rng.randint(-20, 20) * 1_000_000}))  # fmt: skip
                continue
            if r < 0.2 and pending:
                old = rng.choice(pending)
                publish(old.model_copy(update={"seq": seq, "action": m.Action.CANCEL}))
                continue
            lst = rng.choice(lists)
            tid = next_id[0]
            next_id[0] += 1
            publish(m.TargetMessage(
                id=tid, unit=unit, list=lst, lane=rng.randrange(9),
                t_fire_ns=now + rng.randint(300, 1000) * 1_000_000,
                duration_ms=rng.randint(5, 100) if lst == m.TargetList.SPRAY else 0,
                action=m.Action.ADD, seq=seq))  # fmt: skip

    ends = m.PLC_OUTCOMES | {m.Fate.CANCELLED, m.Fate.EXPIRED}
    in_plc: dict[int, bool] = {}  # per id, from its fates in order: may the PLC hold it?
    actions: dict[tuple[int, int], m.Action] = {}  # (id, seq) -> action of that message

    def on_fate(sample: Any) -> None:
        f = m.decode(m.FateMessage, sample.payload.to_bytes())
        fates.append((now_ns(), f))
        if f.fate in (m.Fate.ACCEPTED, m.Fate.UPDATED):
            in_plc[f.id] = True
        elif f.fate == m.Fate.RESENT:
            in_plc[f.id] = False  # sent again as an ADD: in the PLC once that is accepted
        elif f.fate in refusals and f.final and actions.get((f.id, f.seq)) == m.Action.ADD:
            in_plc[f.id] = False

    refusals = {m.Fate.LATE, m.Fate.FULL, m.Fate.INVALID, m.Fate.BUSY, m.Fate.NOT_AUTO}

    def future_targets(now: int) -> set[int]:
        """Targets ahead of their fire time and not settled: queued, in flight or in the PLC
        (not: finished, or an ADD the PLC refused)."""
        settled = {f.id for _, f in fates if f.final and f.fate in ends}
        last: dict[int, m.FateMessage] = {}
        for _, f in fates:
            last[f.id] = f
        # an ADD refused (then, perhaps, an UPDATE of it answered "id already finished")
        settled |= {
            tid for tid, f in last.items()
            if f.fate in refusals and f.final and not in_plc.get(tid, False)
            or f.fate == m.Fate.DUPLICATE and "finished" in f.detail
        }  # fmt: skip
        return {
            tid for tid, t in sent.items()
            if t.action != m.Action.CANCEL and t.t_fire_ns > now + 2_000_000
            and tid not in settled and tid not in dropped
        }  # fmt: skip

    bus.declare_subscriber(m.key_fates(unit), on_fate)
    t_wall = time.monotonic()
    t_start = now_ns()
    plc_task = asyncio.create_task(scan_plc(), name="soft PLC")
    start_gateway()
    op_task = asyncio.create_task(operator(), name="operator")
    while not (gw_box[0] and gw_box[0].plc_mode == 1):
        await asyncio.sleep(0.05)
    faults = ["kill"] * kills + ["restart"] * restarts + ["drop"] * drops + ["step"] * steps
    rng.shuffle(faults)
    gap = sum(FAULT_GAP_S) / 2 + sum(KILL_DOWN_S) / 2
    if drops:
        gap += sum(DROP_S) / 2 * drops / len(faults)
    plc_clock = [7_000_000, 40.0]  # the PLC clock's offset (us) and drift (ppm), as loaded
    until = now_ns() + int((len(faults) * gap + 2.0) * 1e9)
    pub_task = asyncio.create_task(publisher(until), name="publisher")
    checks: list[tuple[int, str, set[int]]] = []
    for fault in faults:
        await asyncio.sleep(rng.uniform(*FAULT_GAP_S))
        now = now_ns()
        checks.append((now, fault, future_targets(now)))
        last_fault[0] = (now, fault)
        if fault == "drop":  # the cable pulled, then plugged in again
            switch.dropped = True
            await asyncio.sleep(rng.uniform(*DROP_S))
            switch.dropped = False
            run.drops += 1
        elif fault == "step":  # the PLC's clock set forward or back (its RTC, a technician)
            lo, hi = STEP_US
            size = round(math.exp(rng.uniform(math.log(lo), math.log(hi))))
            step_us = size if rng.random() < 0.5 else -size
            plc_clock[0] += step_us
            with rt.io_lock:
                rt.set_clock(plc_clock[0], plc_clock[1])
            run.steps += 1
            run.step_sizes_us.append(step_us)
        elif fault == "kill":
            gw = gw_box[0]
            assert gw is not None
            gw_box[0] = None
            gw_tasks[-1].cancel()  # as SIGKILL: nothing more of it reaches the PLC
            await asyncio.wait([gw_tasks[-1]])
            add_counters(gw)
            run.kills += 1
            await asyncio.sleep(rng.uniform(*KILL_DOWN_S))
            start_gateway()
        else:
            with rt.io_lock:  # a power cycle of the PLC: memory and image lost, outputs off
                if keep_image:
                    rt.warm_restart()
                else:
                    for name in ("coils", "holding_registers", "input_registers"):
                        tbl = rt.image.table(name)
                        tbl[:] = [type(tbl[0])()] * len(tbl)
                    rt.cold_restart()
            restarted[0] = True
            run.restarts += 1
        for t in (plc_task, op_task, pub_task, gw_tasks[-1]):
            if t.done() and not t.cancelled() and t.exception() is not None:
                raise RuntimeError(f"{t.get_name()} ended: {t.exception()!r}")
    await pub_task
    await asyncio.sleep(3.0)  # the last targets fire
    run.virtual_s = (now_ns() - t_start) / 1e9
    gw = gw_box[0]
    assert gw is not None
    add_counters(gw)
    gw.stop()
    await asyncio.wait([gw_tasks[-1]], timeout=5)
    for t in (plc_task, op_task):
        t.cancel()
    await asyncio.wait([plc_task, op_task])
    bus.close()
    tmp.cleanup()
    run.wall_s = time.monotonic() - t_wall
    run.targets = len(sent)
    run.gateway_counters = counters
    by_id: dict[int, list[tuple[int, m.FateMessage]]] = {}
    for t_rx, f in fates:
        by_id.setdefault(f.id, []).append((t_rx, f))
    for t_fault, kind, ids in checks:
        box = run.answered_by_kind.setdefault(kind, [0, 0])
        for tid in ids:
            run.future_at_fault += 1
            box[1] += 1
            if any(t_rx > t_fault for t_rx, _ in by_id.get(tid, [])):
                run.answered_after += 1
                box[0] += 1
            else:
                run.lost.append(tid)
                if len(run.lost_detail) < 10:
                    msg = sent[tid]
                    run.lost_detail.append(
                        f"id {tid} ({msg.action.value} seq {msg.seq}, fires "
                        f"{(msg.t_fire_ns - t_fault) / 1e6:.0f} ms after the {kind} at "
                        f"{(t_fault - t_start) / 1e9:.3f} s, published at "
                        f"{(published_ns[tid] - t_start) / 1e9:.4f} s): "
                        + ", ".join(f"{f.fate.value}@{(t - t_start) / 1e9:.3f}"
                                    for t, f in by_id.get(tid, []))
                    )  # fmt: skip
    run.fired_twice = sorted(tid for tid, n in fires.items() if n > 1)
    run.fired = sum(1 for n in fires.values() if n == 1)
    run.fired_reported = sum(
        1 for tid in fires if any(f.fate == m.Fate.FIRED for _, f in by_id.get(tid, []))
    )
    run.without_final = sorted(
        tid
        for tid in sent
        if not any(f.final for _, f in by_id.get(tid, [])) and tid not in dropped
    )
    run.dropped_ids = len(dropped)
    run.unknown_outcome = sum(1 for _, f in fates if f.detail.startswith("outcome not known"))
    run.restart_window = sum(1 for _, f in fates if f.detail.startswith("PLC restarted after"))
    return run


def run_faults(
    kills: int = N_KILLS,
    restarts: int = N_RESTARTS,
    seed: int = 1,
    keep_image: bool = False,
    journal: bool = True,
    drops: int = 0,
    steps: int = 0,
) -> FaultRun:
    """Gateway kills, soft PLC restarts, Modbus link drops and PLC clock steps during one pass,
    in random order, on virtual time. A restart is a power cycle (variables and the Modbus image
    lost) or, with ``keep_image``, a warm restart of the program that keeps the Modbus image (the
    last mailbox batch still in it); a drop fails every Modbus request for
    U(:data:`DROP_S`); a step moves the PLC clock by :data:`STEP_US` either way."""
    from demo.virtual import VIRTUAL_START_NS
    from sim.virtual_loop import run

    return run(
        _fault_loop(kills, restarts, seed, keep_image, journal, drops, steps),
        start_ns=VIRTUAL_START_NS,
    )


def fault_figures(r: FaultRun, command: str) -> list[dict[str, Any]]:
    over = {k: f"{r.max_on_ms.get(k, 0):.1f} of {v:.0f} ms" for k, v in r.limit_ms.items()}
    where = (
        f"virtual time, in process: the real ST application on the soft PLC (cold restarts: "
        f"memory lost, outputs off), the real gateway (a kill: its task cancelled, a new gateway "
        f"with fresh memory {KILL_DOWN_S[0] * 1e3:.0f}-{KILL_DOWN_S[1] * 1e3:.0f} ms later), a "
        f"synthetic publisher (a target every {TARGET_EVERY_S[0] * 1e3:.0f}-"
        f"{TARGET_EVERY_S[1] * 1e3:.0f} ms, 1 in 6 re-planned, 1 in 20 cancelled), an operator "
        f"acknowledging and selecting AUTO; {r.virtual_s:.0f} s virtual, {r.wall_s:.0f} s wall"
    )
    out = [
        {"name": "faults injected: gateway kills / PLC restarts", "value": f"{r.kills} / {r.restarts}",
         "unit": "", "command": command, "note": where},
        {"name": "targets ahead at a fault, answered after it", "value":
         f"{r.answered_after} of {r.future_at_fault}", "unit": "(fault, target) pairs",
         "command": command, "note": f"{r.targets} targets published; never answered after a "
         f"fault: {len(set(r.lost))} ids {sorted(set(r.lost))[:8]}; not counted: "
         f"{r.dropped_no_gateway} messages of {r.dropped_ids} targets published while no gateway "
         f"ran (the bus drops them; the publisher does not send them again); final fates "
         f"'outcome not known' (ring overwritten while no gateway ran) {r.unknown_outcome}, "
         f"'PLC restarted after its fire time' {r.restart_window}; targets without a final "
         f"fate by the end (besides the dropped): {len(r.without_final)}"},
        {"name": "targets fired twice", "value": len(r.fired_twice), "unit": "targets",
         "command": command, "note": f"the PLC's outcome ring read after every scan (truth): "
         f"{r.fired} fired once, {r.fired_reported} of them reported fired; {r.shots} valve "
         f"switch-ons in the coil trace; twice: "
         f"{r.fired_twice[:8]}; the operator found the PLC out of AUTO {r.auto_selects} "
         f"times (0.1 s rounds); gateway fates cleared {r.gateway_counters.get('fate_cleared', 0)}"},
        {"name": "valve on-times above the PLC's maximum", "value": r.over_limit, "unit": "shots",
         "command": command, "note": f"coil trace; longest: {over}"},
    ]  # fmt: skip
    if r.drops or r.steps:
        fig = fault_figures_new(r, command)
        return [*out, *fig]
    return out


def fault_figures_new(r: FaultRun, command: str) -> list[dict[str, Any]]:
    """The figures of link drops and clock steps (added to :func:`fault_figures`)."""
    errs = sorted(r.fire_errors_ms)
    by_kind = ", ".join(f"{k} {a} of {n}" for k, (a, n) in sorted(r.answered_by_kind.items()))
    fwd = sum(1 for x in r.step_sizes_us if x > 0)
    return [
        {"name": "faults injected: Modbus link drops / PLC clock steps",
         "value": f"{r.drops} / {r.steps}", "unit": "", "command": command,
         "note": f"drops of {DROP_S[0] * 1e3:.0f}-{DROP_S[1] * 1e3:.0f} ms (every request fails); "
         f"steps of the PLC clock {STEP_US[0] / 1e3:.0f} ms - {STEP_US[1] / 1e6:.0f} s, "
         f"{fwd} forward, {r.steps - fwd} back"},
        {"name": "targets ahead at a fault, answered after it, by fault", "value": by_kind,
         "unit": "(fault, target) pairs", "command": command, "note": ""},
        {"name": "targets fired late / early", "value":
         f"{sum(r.late.values())} / {sum(r.early.values())}", "unit": "targets",
         "command": command, "note": f"more than {LATE_MS:.0f} ms after / before the nearest "
         f"fire time published for the target (truth: the PLC's ring, the PLC clock's known "
         f"offset); by the last fault before: late {r.late}, early {r.early}; of "
         f"{len(errs)} fired: error median {_pct(errs, 50):+.2f} ms, min "
         f"{errs[0] if errs else 0:+.2f}, max {errs[-1] if errs else 0:+.2f} ms; "
         f"{'; '.join(r.late_detail[:5])}"},
    ]  # fmt: skip


# ---------------------------------------------------------------------------------- figures
def _pct(xs: list[float], q: float) -> float:
    if not xs:
        return 0.0
    ys = sorted(xs)
    return ys[min(len(ys) - 1, int(len(ys) * q / 100))]


def figures_of(t: Tally, command: str) -> list[dict[str, Any]]:
    extra = ", ".join(f"{k} {v}" for k, v in t.extra.items())
    note = (
        f"{t.inputs} inputs, {t.rejected} rejected cleanly, {t.crashes} crashes, {t.hangs} hangs "
        f"(> {HANG_S:.0f} s); per input median {_pct(t.times, 50) * 1e3:.3f} ms, p99.9 "
        f"{_pct(t.times, 99.9) * 1e3:.2f} ms, slowest {t.slowest_s * 1e3:.2f} ms (wall time, "
        f"2 cores shared with other work); {extra}"
    )
    if t.failures:
        note += "; first failures: " + " | ".join(t.failures)
    return [
        {"name": f"fuzzed {t.kind}: inputs", "value": t.inputs, "unit": "inputs",
         "command": command, "note": note},
        {"name": f"fuzzed {t.kind}: crashes", "value": t.crashes, "unit": "inputs",
         "command": command, "note": "an exception escaping the handler or caught as a bug"},
        {"name": f"fuzzed {t.kind}: hangs", "value": t.hangs, "unit": "inputs",
         "command": command, "note": f"one input > {HANG_S:.0f} s wall time"},
        {"name": f"fuzzed {t.kind}: slowest input", "value": t.slowest_s * 1e3, "unit": "ms",
         "command": command, "note": t.slowest_input},
    ]  # fmt: skip


FUZZ_KINDS = ("targets", "commands", "modbus", "units", "st", "hmi")
"""The fuzzed kinds, by the names ``--parts`` takes (``fuzz`` means all of them)."""


def run_fuzz(n: int, seed: int = 1, kinds: tuple[str, ...] = FUZZ_KINDS) -> list[Tally]:
    """The ``kinds`` (default: every kind), ``n`` inputs each; the tallies in the order of
    :data:`FUZZ_KINDS` (targets, commands, modbus, unit files, ST sources, HMI requests)."""
    quiet = {name: logging.getLogger(name) for name in ("gateway", "plc.runtime.modbus_pdu")}
    levels = {name: lg.level for name, lg in quiet.items()}
    for lg in quiet.values():  # every rejected input logs a line: 100,000 of them
        lg.setLevel(logging.ERROR)
    try:
        return _run_fuzz(n, seed, kinds)
    finally:
        for name, lg in quiet.items():
            lg.setLevel(levels[name])


def _run_fuzz(n: int, seed: int, kinds: tuple[str, ...]) -> list[Tally]:
    out: list[Tally] = []
    if "targets" in kinds or "commands" in kinds:
        t0 = time.monotonic()
        targets, commands = asyncio.run(
            _fuzz_gateway(n if "targets" in kinds else 0, n if "commands" in kinds else 0, seed)
        )
        log.info("gateway fuzz: %.1f s", time.monotonic() - t0)
        out += [t for k, t in (("targets", targets), ("commands", commands)) if k in kinds]
    for kind, run in (
        ("modbus", _fuzz_modbus),
        ("units", _fuzz_unit_files),
        ("st", _fuzz_st_sources),
    ):
        if kind in kinds:
            t0 = time.monotonic()
            out.append(run(n, seed))
            log.info("%s fuzz: %.1f s", kind, time.monotonic() - t0)
    if "hmi" in kinds:
        from bench import fuzz_hmi

        t0 = time.monotonic()
        out.append(fuzz_hmi.run(n, seed))
        log.info("hmi fuzz: %.1f s", time.monotonic() - t0)
    return out


N_QUICK_FAULTS = 3


def main(quick: bool = False, seed: int = 1, parts: str = "fuzz,faults") -> list[dict[str, Any]]:
    """The figures; ``quick``: :data:`N_QUICK` inputs of each kind and
    :data:`N_QUICK_FAULTS` faults of each kind; ``parts``: ``fuzz``, ``faults`` or both."""
    command = ".venv/bin/python -m bench.bench_reliability --quick" if quick else COMMAND
    out: list[dict[str, Any]] = []
    asked = {p.strip() for p in parts.split(",")}
    kinds = FUZZ_KINDS if "fuzz" in asked else tuple(k for k in FUZZ_KINDS if k in asked)
    if kinds:
        for t in run_fuzz(N_QUICK if quick else N_FULL, seed, kinds):
            out += figures_of(t, command)
    if "faults" in asked or "kills" in asked:
        n = N_QUICK_FAULTS if quick else None
        t0 = time.monotonic()
        r = run_faults(n or N_KILLS, n or N_RESTARTS, seed)
        log.info("fault injection: %.1f s", time.monotonic() - t0)
        out += fault_figures(r, command)
    if "faults" in asked or "links" in asked:  # link drops and clock steps, a pass of their own
        n = N_QUICK_FAULTS if quick else None
        t0 = time.monotonic()
        r = run_faults(0, 0, seed, drops=n or N_DROPS, steps=n or N_STEPS)
        log.info("link drops and clock steps: %.1f s", time.monotonic() - t0)
        out += fault_figures(r, command)
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help=f"{N_QUICK} inputs of each kind")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--parts",
        default="fuzz,faults",
        help="comma-separated: fuzz (every fuzzed kind) or some of "
        f"{', '.join(FUZZ_KINDS)}; faults (both passes) or kills (gateway kills, PLC restarts) "
        "or links (link drops, clock steps) (default: fuzz,faults)",
    )
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("gateway").setLevel(logging.CRITICAL)  # every rejected message logs a line
    for fig in main(args.quick, args.seed, args.parts):
        print(f"{fig['name']}: {fig['value']} {fig['unit']}  ({fig['note']})")
    sys.exit(0)
