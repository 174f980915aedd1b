"""The HMI against the real gateway process logic (gateway.core.Gateway) and the gateway's fake PLC.

This is the contract test between the two parts: the status the gateway really publishes is
rendered, and a manual check sent from the page's API arrives in the PLC's ManualRequest words
and the PLC's answer comes back to the page.
"""

from __future__ import annotations

import asyncio
import contextlib

import zenoh

from clocksync.config import ClockSyncSection
from gateway.config import GatewayConfig, GatewaySection, ZenohSettings
from gateway.core import Gateway
from hmi.bridge import zenoh_config
from plclink.link import ModbusTarget
from testkit.fake_plc import FakePlc
from testkit.hmi_rig import rig, wait_state
from testkit.ports import free_port

MANUAL_KIND_NOZZLE = 2  # ManualRequest[1] for a nozzle pulse (docs/plc-interface.md)


async def _stop(gw: Gateway, task: asyncio.Task[None]) -> None:
    """Stop the gateway, cancelling again while it runs on.

    A cancel that lands while pymodbus completes a request can be swallowed (Python 3.11's
    wait_for), and the gateway's loop then goes on in state "cancelling"; one cancel is not always
    enough (reported to the gateway's owner).
    """
    async with asyncio.timeout(10):
        while not task.done():
            gw.stop()
            await asyncio.wait([task], timeout=0.05)
    with contextlib.suppress(asyncio.CancelledError):
        await task


def test_hmi_with_the_gateway_and_a_fake_plc() -> None:
    async def scenario() -> None:
        plc = FakePlc()
        plc_port = await plc.start()
        zport = free_port()
        endpoint = f"tcp/127.0.0.1:{zport}"
        session = await asyncio.to_thread(zenoh.open, zenoh_config(connect=[], listen=[endpoint]))
        config = GatewayConfig(
            unit="unit1",
            modbus=ModbusTarget(kind="tcp", host="127.0.0.1", port=plc_port, timeout_s=0.2),
            zenoh=ZenohSettings("peer", [endpoint], []),
            gateway=GatewaySection(status_period_ms=50.0),
            clocksync=ClockSyncSection(period_ms=20.0),
        )
        gw = Gateway(config, session, pmap=plc.map)
        task = asyncio.create_task(gw.run())
        try:
            async with rig(with_gateway=False, zenoh_connect=(endpoint,), login="ada") as r:
                async with r.http.ws_connect(f"{r.base}/ws") as ws:
                    s = await wait_state(
                        ws,
                        lambda s: (
                            s["gateway"]["state"] == "live"
                            and s["status"]["plc_connected"]
                            and s["clock"] is not None
                            and s["clock"]["valid"]
                        ),
                    )
                    assert s["flags"]["heartbeat_ok"] is True
                    assert len(s["lists"]) == 3
                    assert "received" in s["status"]["gateway_counters"]
                    # ShotCount arrives through the gateway; the fake PLC has no coils to read
                    assert s["actuators"]["reported"]["shots"] is True
                    assert [c["shots"] for c in s["actuators"]["cylinders"]] == [0] * 18

                    status, answer = await r.post(
                        "manual",
                        {
                            "payload": {"kind": "pulse_nozzle", "index": 4, "pulse_ms": 30},
                        },
                    )
                    assert status == 200, answer
                    request_id = answer["reply"]["request_id"]
                    assert [plc.get("ManualRequest", i) for i in range(4)] == [
                        request_id,
                        MANUAL_KIND_NOZZLE,
                        4,
                        30,
                    ]
                    # the fake PLC answers 1; with the test names that is MrAccepted
                    assert answer["outcome"] == "accepted"
                    assert answer["reason"] == (
                        f"PLC result 1 MrAccepted: pulse started (request id {request_id})"
                    )

                    status, answer = await r.post("ack_fault", {})
                    assert status == 200 and answer["outcome"] == "accepted"

                    # the PLC goes away: the gateway stops publishing but still answers, and
                    # the page says "PLC not reachable", not "no gateway"
                    await plc.stop()
                    s = await wait_state(
                        ws,
                        lambda s: (
                            s["status"]["plc_connected"] is False
                            and s["gateway"]["state"] == "live"
                        ),
                    )
                    status, answer = await r.post("ack_fault", {})
                    assert answer["outcome"] == "refused"
                    assert "PLC not connected" in answer["reason"]
        finally:
            await _stop(gw, task)
            await asyncio.to_thread(session.close)
            await plc.stop()

    asyncio.run(scenario())
