"""The HMI server on a free loopback port against a fake gateway on Zenoh."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

from gateway.messages import Fate, FateMessage, ManualCommand, key_status
from hmi.access import RateLimit
from testkit.fake_gateway import MODE_AUTO
from testkit.hmi_rig import rig, wait_state


def _live(s: dict) -> bool:
    return s["gateway"]["state"] == "live"


def test_websocket_pushes_the_gateway_status() -> None:
    async def scenario() -> None:
        async with rig() as r:
            async with r.http.ws_connect(f"{r.base}/ws") as ws:
                s = await wait_state(ws, _live)
                assert s["unit"] == "unit1"
                assert s["status"]["mode"] == {"code": 2, "name": "MANUAL"}
                assert s["status"]["plc_connected"] is True
                assert s["flags"]["machine_stopped"] is True
                assert s["clock"]["verdict"] == "good enough to fire"
                assert s["clock"]["offset_us"] == -1234567.8
                assert [row["pending"] for row in s["lists"]] == [2, 1, 3]
                assert s["lists"][2]["fired"] == r.gateway.counters["spray"]["fired"]
                cyl, noz = s["actuators"]["cylinders"], s["actuators"]["nozzles"]
                assert len(cyl) == 18 and len(noz) == 9
                assert [c["index"] for c in cyl if c["on"]] == [4, 13]
                assert [n["index"] for n in noz if n["on"]] == [2]
                assert cyl[13]["shots"] == 113 and noz[2]["shots"] == 120

                # a change at the gateway reaches the page
                with r.gateway.lock:
                    r.gateway.fault_code = 2
                    r.gateway.pending = [0, 5, 0]
                    r.gateway.outputs = [i == 0 for i in range(27)]
                    r.gateway.shot_count[0] += 1
                s = await wait_state(ws, lambda s: s["status"]["fault"]["code"] == 2)
                assert s["status"]["fault"] == {
                    "latched": True,
                    "code": 2,
                    "name": "2 FaultClockSync",
                    "text": "clock sync reported bad in AUTO",
                }
                assert [row["pending"] for row in s["lists"]] == [0, 5, 0]
                cyl = s["actuators"]["cylinders"]
                assert [c["index"] for c in cyl if c["on"]] == [0] and cyl[0]["shots"] == 101

                # fates are shown and counted
                r.gateway.publish_fate(
                    FateMessage(
                        unit="unit1",
                        id=77,
                        seq=1,
                        fate=Fate.ACCEPTED,
                        final=True,
                        plc_code=1,
                        t_ns=5,
                    )
                )
                s = await wait_state(ws, lambda s: s["fates"]["counts"].get("accepted") == 1)
                assert s["fates"]["recent"][0]["id"] == 77

    asyncio.run(scenario())


def test_manual_check_reaches_the_queryable_and_the_answer_comes_back(tmp_path: Path) -> None:
    log_path = tmp_path / "requests.jsonl"

    async def scenario() -> None:
        async with rig(request_log=log_path, login="ada") as r:
            async with r.http.ws_connect(f"{r.base}/ws") as ws:
                await wait_state(ws, _live)
                body = {"payload": {"kind": "pulse_cylinder", "index": 10, "pulse_ms": 120}}
                status, answer = await r.post("manual", body)
                assert status == 200
                assert answer["outcome"] == "accepted"
                assert answer["reason"] == "PLC result 1 MrAccepted: pulse started (request id 1)"
                assert answer["account"] == "ada"
                assert answer["reply"] == {"ok": True, "request_id": 1, "result": 1}
                name, sent = r.gateway.queries[-1]
                assert name == "manual"
                assert ManualCommand.model_validate(sent) == ManualCommand(
                    kind="pulse_cylinder", index=10, pulse_ms=120
                )

                # the PLC's interlocks come back as refusals with their reason
                with r.gateway.lock:
                    r.gateway.machine_stopped = False
                body["payload"] = {"kind": "run_rank", "index": 2, "pulse_ms": 50}
                _, answer = await r.post("manual", body)
                assert answer["outcome"] == "refused"
                assert "MrMachineMoving" in answer["reason"]
                with r.gateway.lock:
                    r.gateway.machine_stopped = True
                    r.gateway.mode = MODE_AUTO
                _, answer = await r.post("manual", body)
                assert answer["outcome"] == "refused"
                assert "MrNotManual" in answer["reason"]

                # fault acknowledge and mode requests go through the same queryable
                _, answer = await r.post("mode", {"payload": {"mode": "manual"}})
                assert answer["outcome"] == "accepted"
                _, answer = await r.post("ack_fault", {})
                assert answer["outcome"] == "accepted"
                assert r.gateway.queries[-1] == ("ack_fault", None)  # no payload
                lead = {"lead_time_us": [8000, 8000, 5000]}
                _, answer = await r.post("lead_times", {"payload": lead})
                assert answer["outcome"] == "accepted"
                assert r.gateway.queries[-1] == ("lead_times", lead)
                assert [q[0] for q in r.gateway.queries] == [
                    "manual",
                    "manual",
                    "manual",
                    "mode",
                    "ack_fault",
                    "lead_times",
                ]

                # every request is in the page's log and in the file, with who and when
                s = await wait_state(ws, lambda s: len(s["requests"]) == 6)
                assert [q["outcome"] for q in s["requests"]] == [
                    "accepted",
                    "accepted",
                    "accepted",
                    "refused",
                    "refused",
                    "accepted",
                ]
                assert all(q["account"] == "ada" and q["t_utc"] for q in s["requests"])
                lines = [json.loads(x) for x in log_path.read_text().splitlines()]
                assert [x["command"] for x in lines] == [
                    "manual",
                    "manual",
                    "manual",
                    "mode",
                    "ack_fault",
                    "lead_times",
                ]
                assert lines[0]["payload"] == {
                    "kind": "pulse_cylinder",
                    "index": 10,
                    "pulse_ms": 120,
                }
                assert lines[0]["remote"] == "127.0.0.1"

    asyncio.run(scenario())


def test_no_gateway_then_gateway_gone() -> None:
    async def scenario() -> None:
        # nobody listens on the endpoint: never a status, commands get no answer
        async with rig(with_gateway=False, cmd_timeout_s=0.5, login="ada") as r:
            async with r.http.ws_connect(f"{r.base}/ws") as ws:
                s = await wait_state(ws, lambda s: True)
                assert s["gateway"] == {
                    "state": "never",
                    "age_s": None,
                    "stale_after_s": 2.0,
                    "statuses": 0,
                }
                assert s["status"] is None and s["flags"] is None and s["clock"] is None
                status, answer = await r.post("ack_fault", {"payload": None})
                assert status == 504
                assert answer["outcome"] == "no answer"
                assert "no gateway answered weeder/unit1/cmd/ack_fault" in answer["reason"]

        # a gateway that goes away: "absent", with the age of the last status growing
        async with rig(stale_after_s=0.3) as r:
            gw = r.gateway
            async with r.http.ws_connect(f"{r.base}/ws") as ws:
                await wait_state(ws, _live)
                await asyncio.to_thread(gw.close)
                s = await wait_state(ws, lambda s: s["gateway"]["state"] == "absent")
                assert s["gateway"]["age_s"] > 0.3
                assert s["status"]["mode"]["name"] == "MANUAL"  # last known, shown as stale
                later = await wait_state(
                    ws, lambda t: t["gateway"]["age_s"] > s["gateway"]["age_s"]
                )
                assert later["gateway"]["state"] == "absent"
                # it comes back on the same endpoint: the HMI reconnects by itself
                await asyncio.to_thread(gw.open)
                gw.start_publishing(0.05)
                await wait_state(ws, _live)

    asyncio.run(scenario())


def test_gateway_without_plc_is_told_apart_from_no_gateway() -> None:
    # the gateway stops publishing while it has no PLC, but still answers cmd/status
    async def scenario() -> None:
        async with rig(publish=False, stale_after_s=0.4) as r:
            with r.gateway.lock:
                r.gateway.connected = False
            async with r.http.ws_connect(f"{r.base}/ws") as ws:
                s = await wait_state(ws, _live)
                assert s["status"]["plc_connected"] is False
                assert r.gateway.status_queries >= 1
                assert r.gateway.queries == []
                # and while statuses flow, nobody asks
                r.gateway.start_publishing(0.05)
                s = await wait_state(ws, lambda s: s["gateway"]["statuses"] > 20)
                asked = r.gateway.status_queries
                n = s["gateway"]["statuses"]
                await wait_state(ws, lambda s: s["gateway"]["statuses"] > n + 40)
                assert r.gateway.status_queries <= asked + 1  # at most the one in flight

    asyncio.run(scenario())


def test_malformed_gateway_messages_are_rejected_counted_and_survived() -> None:
    async def scenario() -> None:
        async with rig() as r:
            async with r.http.ws_connect(f"{r.base}/ws") as ws:
                await wait_state(ws, _live)
                gw = r.gateway
                good = json.loads(gw.status().model_dump_json())
                gw.publish_raw(key_status("unit1"), b"\xff\x00 not json")
                gw.publish_raw(key_status("unit1"), json.dumps({**good, "v": 2}).encode())
                gw.publish_raw(key_status("unit1"), json.dumps({**good, "mode": "AUTO"}).encode())
                gw.publish_raw(key_status("unit1"), json.dumps({**good, "unit": "unit9"}).encode())
                gw.publish_raw("weeder/unit1/fates", b'{"v": 1, "unit": "unit1"}')
                s = await wait_state(
                    ws, lambda s: s["rejected"]["status"] == 4 and s["rejected"]["fates"] == 1
                )
                reasons = " | ".join(e["reason"] for e in s["rejected"]["last"])
                assert "invalid StatusMessage: v:" in reasons
                assert "invalid StatusMessage: mode:" in reasons
                assert "status of unit 'unit9'" in reasons
                assert "invalid FateMessage" in reasons
                # still alive and still taking good statuses
                n = s["gateway"]["statuses"]
                s = await wait_state(ws, lambda s: s["gateway"]["statuses"] > n + 2)
                assert s["gateway"]["state"] == "live"

                # garbage from a browser is counted, the connection stays up
                await ws.send_str("{{{ nonsense")
                await ws.send_str(json.dumps({"type": "hack"}))
                await ws.send_str(json.dumps({"type": "ping"}))
                s = await wait_state(ws, lambda s: s["rejected"]["browser"] == 2)
                assert s["gateway"]["state"] == "live"

    asyncio.run(scenario())


def test_invalid_commands_are_refused_and_never_sent() -> None:
    async def scenario() -> None:
        # an admin may send every command; no rate limit in the way of the cases
        async with rig(login="ada", cmd_limit=RateLimit(rate_per_s=100.0, burst=100)) as r:
            ok = {"payload": {"kind": "pulse_nozzle", "index": 3, "pulse_ms": 40}}
            cases = [
                ("manual", "not json at all", "body: not JSON"),
                ("manual", [1, 2], "body: expected a JSON object"),
                # who sends it is the session's account, never a name in the body
                ("manual", {**ok, "operator": "Ana"}, "body: unknown keys ['operator']"),
                ("manual", {**ok, "extra": 1}, "body: unknown keys ['extra']"),
                (
                    "manual",
                    {**ok, "payload": {**ok["payload"], "kind": "fire_all"}},
                    "payload.kind",
                ),
                ("manual", {**ok, "payload": {**ok["payload"], "pulse_ms": 0}}, "payload.pulse_ms"),
                ("manual", {**ok, "payload": {**ok["payload"], "index": 9}}, "payload.index: 9"),
                (
                    "manual",
                    {**ok, "payload": {"kind": "pulse_cylinder", "index": 18, "pulse_ms": 5}},
                    "expected 0..17",
                ),
                (
                    "manual",
                    {**ok, "payload": {"kind": "run_rank", "index": 3, "pulse_ms": 5}},
                    "0..2",
                ),
                ("mode", {"payload": {"mode": "safe"}}, "payload.mode"),
                ("ack_fault", {"payload": {"x": 1}}, "takes no payload"),
                (
                    "lead_times",
                    {"payload": {"lead_time_us": [1, 2]}},
                    "payload.lead_time_us",
                ),
                ("status", {}, "command 'status': expected one of"),
                ("reboot", {}, "command 'reboot'"),
            ]
            for name, body, expected in cases:
                status, answer = await r.post(name, body)
                assert status == 400, (name, body, answer)
                assert answer["outcome"] == "invalid"
                assert expected in answer["reason"], (expected, answer["reason"])
            # a page of another site may not command the machine
            status, answer = await r.post("manual", ok, headers={"Origin": "http://evil.example"})
            assert status == 403
            assert r.gateway.queries == []
            async with r.http.get(f"{r.base}/api/state") as resp:
                state = await resp.json()
            assert state["rejected"]["commands"] == len(cases)
            # the valid one does go through
            status, answer = await r.post("manual", ok, headers={"Origin": r.base})
            assert status == 200 and answer["outcome"] == "accepted"
            assert len(r.gateway.queries) == 1

    asyncio.run(scenario())


def test_several_browsers_and_one_that_drops() -> None:
    async def scenario() -> None:
        async with rig() as r:
            a = await r.http.ws_connect(f"{r.base}/ws")
            b = await r.http.ws_connect(f"{r.base}/ws")
            c = await r.http.ws_connect(f"{r.base}/ws")
            for ws in (a, b, c):
                await wait_state(ws, _live)
            assert len(r.server._clients) == 3
            # one browser vanishes without a close handshake, one closes properly
            b._response.connection.transport.abort()
            await c.close()
            with r.gateway.lock:
                r.gateway.pending = [9, 9, 9]
            s = await wait_state(a, lambda s: [x["pending"] for x in s["lists"]] == [9, 9, 9])
            assert s["gateway"]["state"] == "live"
            async with asyncio.timeout(15):
                while len(r.server._clients) != 1:
                    await wait_state(a, lambda s: True)
            # the page itself and its assets are served
            async with r.http.get(f"{r.base}/") as resp:
                html = await resp.text()
                assert resp.status == 200 and "Manual valve check" in html
            for asset in ("hmi.js", "hmi.css"):
                async with r.http.get(f"{r.base}/static/{asset}") as resp:
                    assert resp.status == 200
            await a.close()

    asyncio.run(scenario())


def test_the_page_fetches_nothing_from_elsewhere() -> None:
    static = Path(__file__).resolve().parent.parent / "static"
    for path in static.iterdir():
        text = path.read_text(encoding="utf-8")
        for needle in ("http://", "https://", "//cdn", "@import"):
            assert needle not in text, f"{path.name} refers to {needle}"
