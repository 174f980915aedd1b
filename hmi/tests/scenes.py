"""A filled-in unit for the page tests and the documentation screenshot."""

from __future__ import annotations

from gateway.messages import Fate, FateMessage
from testkit.hmi_rig import Rig


async def technician_session(r: Rig) -> None:
    """What a technician's check looks like: fates arrived, one pulse accepted, one refused."""
    assert r.gateway is not None
    for k, (fate, code) in enumerate([(Fate.ACCEPTED, 1), (Fate.LATE, 5), (Fate.BUSY, 8)]):
        r.gateway.publish_fate(
            FateMessage(
                unit="unit1",
                id=1000 + k,
                seq=k,
                fate=fate,
                final=True,
                plc_code=code,
                t_ns=k,
                latency_us=850 + 40 * k,
            )
        )
    await r.post(
        "manual",
        {"payload": {"kind": "pulse_cylinder", "index": 4, "pulse_ms": 60}},
    )
    await r.post(
        "manual",
        {"payload": {"kind": "pulse_nozzle", "index": 2, "pulse_ms": 5000}},
    )
