"""One bad input never stops the gateway (hardening): hostile target messages are rejected,
counted, logged and answered with fate ``invalid`` where they carry an id; a target whose fire
time cannot be converted is refused alone; a command handler's exception is answered. After each,
the gateway still runs and still takes a good message. Against the fake PLC."""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Iterator

import pytest
import zenoh

from clocksync.estimator import ClockEstimate
from gateway import messages as m
from gateway.core import Gateway
from gateway.tests.conftest import fake_plc_rig, target, until

S = 1_000_000_000


def run(coro: object) -> None:
    asyncio.run(coro)  # type: ignore[arg-type]


def alive(gw: Gateway) -> bool:
    return bool(gw._tasks) and not any(t.done() for t in gw._tasks)


def raw(good: m.TargetMessage, **change: object) -> bytes:
    """The good message's JSON with some keys replaced (``json.dumps`` writes NaN, Infinity)."""
    return json.dumps({**json.loads(m.encode(good)), **change}).encode()


def hostile(unit: str, t0: int) -> Iterator[tuple[int, bytes]]:
    """(id, payload): each payload invalid by the schema, each with a readable id."""
    base = 4100
    cases: list[dict[str, object]] = [
        {"t_fire_ns": 10**400},  # the message: valid JSON, overflowed the conversion
        {"t_fire_ns": 2**63},  # beyond a signed 64-bit time: was masked
        {"t_fire_ns": -1},
        {"x_mm": float("nan")},
        {"y_mm": float("inf")},
        {"x_mm": -float("inf")},
        {"p_weed": float("nan")},
        {"x_mm": 1e9},  # 1000 km from the vehicle
        {"unit": unit * 1000},  # oversized string
        {"lane": "3"},  # wrong type
        {"duration_ms": True},  # bool for a number
        {"duration_ms": 65535},  # the PLC reads an INT: -1
        {"seq": 10**400},
    ]
    for i, change in enumerate(cases):
        tid = base + i
        yield tid, raw(target(unit, tid, t0, seq=1), **change)


def test_hostile_targets_rejected_and_the_gateway_goes_on(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    a, b = zenoh_pair

    async def body() -> None:
        async with fake_plc_rig(a, b) as rig:
            plc, unit, gw, fates, pub = rig.plc, rig.unit, rig.gw, rig.fates, rig.pub
            t0 = time.monotonic_ns() + 3 * S
            bad = list(hostile(unit, t0))
            no_id = [b"x" * (m.PAYLOAD_MAX_BYTES + 1), b"[" * 50_000, b'{"id": 10' + b"0" * 400]
            for _, payload in bad:
                pub.put(payload)
            for payload in no_id:
                pub.put(payload)
            good = target(unit, 4200, t0, seq=1)
            pub.put(m.encode(good))
            n = len(bad) + len(no_id)
            await until(
                lambda: gw.counters.rejected == n and m.Fate.ACCEPTED in fates.of(4200),
                10,
                lambda: f"{n} rejected, 4200 accepted: {gw.counters.as_dict()}",
            )
            for tid, _ in bad:
                await until(lambda tid=tid: m.Fate.INVALID in fates.of(tid), 5, f"{tid} invalid")
                (fm,) = fates.of_id(tid)
                assert fm.final and fm.detail.startswith("rejected by the gateway")
                assert len(fm.detail) <= 300
            seqs = {f.id: f.seq for f in fates.fates if f.fate == m.Fate.INVALID}
            assert seqs[4100] == 1 and seqs[4100 + 12] == -1  # seq 10**400: not readable
            assert not set(plc.stats.accepted) & {tid for tid, _ in bad}
            assert gw.counters.handler_errors == 0
            assert alive(gw)
            # and later still: a second good message after all that
            pub.put(m.encode(target(unit, 4201, t0 + 10_000_000, seq=2)))
            await until(lambda: m.Fate.ACCEPTED in fates.of(4201), 5, "4201 accepted")
            assert alive(gw)

    run(body())


def test_wrong_unit_answered_invalid(zenoh_pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = zenoh_pair

    async def body() -> None:
        async with fake_plc_rig(a, b) as rig:
            plc, gw, fates, pub = rig.plc, rig.gw, rig.fates, rig.pub
            t0 = time.monotonic_ns() + 3 * S
            pub.put(m.encode(target("elsewhere", 4300, t0, seq=5)))
            await until(lambda: m.Fate.INVALID in fates.of(4300), 5, "4300 invalid")
            assert "elsewhere" in fates.of_id(4300)[0].detail
            assert gw.counters.rejected == 1 and 4300 not in plc.stats.accepted

    run(body())


def test_unconvertible_fire_time_refuses_that_target_only(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A fire time the clock conversion cannot take (here: the conversion raises, as
    ``10**400 / 1000.0`` did) is refused with fate invalid; the batch and the sender go on."""
    a, b = zenoh_pair
    poison = time.monotonic_ns() + 3 * S + 777
    real = ClockEstimate.to_plc_us

    def to_plc_us(self: ClockEstimate, pc_ns: int) -> int:
        if pc_ns == poison:
            raise OverflowError("integer division result too large for a float")
        return real(self, pc_ns)

    monkeypatch.setattr(ClockEstimate, "to_plc_us", to_plc_us)

    async def body() -> None:
        async with fake_plc_rig(a, b) as rig:
            plc, unit, gw, fates, pub = rig.plc, rig.unit, rig.gw, rig.fates, rig.pub
            pub.put(m.encode(target(unit, 4400, poison - 1_000_000, seq=1)))
            pub.put(m.encode(target(unit, 4401, poison, seq=2)))
            pub.put(m.encode(target(unit, 4402, poison + 1_000_000, seq=3)))
            await until(
                lambda: (
                    m.Fate.INVALID in fates.of(4401)
                    and m.Fate.ACCEPTED in fates.of(4400)
                    and m.Fate.ACCEPTED in fates.of(4402)
                ),
                10,
                "4401 invalid, 4400 and 4402 accepted",
            )
            assert "not convertible" in fates.of_id(4401)[0].detail
            assert gw.counters.rejected == 1 and 4401 not in plc.stats.accepted
            assert alive(gw)
            pub.put(m.encode(target(unit, 4403, poison + 2_000_000, seq=4)))
            await until(lambda: m.Fate.ACCEPTED in fates.of(4403), 5, "4403 accepted")

    run(body())


def test_command_errors_are_answered_and_the_gateway_goes_on(
    zenoh_pair: tuple[zenoh.Session, zenoh.Session], monkeypatch: pytest.MonkeyPatch
) -> None:
    a, b = zenoh_pair

    async def body() -> None:
        async with fake_plc_rig(a, b) as rig:
            plc, unit, gw = rig.plc, rig.unit, rig.gw

            def query(name: str, payload: bytes | None = None) -> dict:
                replies = list(b.get(m.key_cmd(unit, name), payload=payload, timeout=5.0))
                assert len(replies) == 1, "no reply"
                return json.loads(replies[0].ok.payload.to_bytes())

            loop = asyncio.get_running_loop()

            async def ask(name: str, payload: bytes | None = None) -> dict:
                return await loop.run_in_executor(None, query, name, payload)

            before = [plc.get("LeadTimeUs", i) for i in range(3)]
            for payload in (
                b'{"lead_time_us": [1' + b"0" * 400 + b", 0, 0]}",  # was masked into a DINT
                b'{"lead_time_us": [-5, 0, 0]}',
                b'{"lead_time_us": [1.5, 2, 3]}',
                b'{"lead_time_us": [NaN, 2, 3]}',
            ):
                r = await ask("lead_times", payload)
                assert not r["ok"] and "lead_time_us" in r["error"], r
            assert [plc.get("LeadTimeUs", i) for i in range(3)] == before
            r = await ask("manual", b'{"kind": "pulse_nozzle", "index": true, "pulse_ms": 30}')
            assert not r["ok"] and "index" in r["error"], r
            r = await ask("manual", b"x" * (m.PAYLOAD_MAX_BYTES + 1))
            assert not r["ok"], r

            real = gw.command

            async def broken(name: str, payload: bytes) -> dict:
                if name == "ack_fault":
                    raise RuntimeError("a bug in a command")
                return await real(name, payload)

            monkeypatch.setattr(gw, "command", broken)
            r = await ask("ack_fault")
            assert not r["ok"] and "internal error" in r["error"], r
            assert gw.counters.handler_errors == 1
            r = await ask("status")
            assert r["ok"] and r["status"]["unit"] == unit
            assert alive(gw)

    run(body())
