"""The page in a real (headless) browser against the fake gateway."""

from __future__ import annotations

import asyncio
import struct
from html.parser import HTMLParser
from pathlib import Path

import pytest

from hmi.tests.browser import CHROMIUM, DevToolsPage
from hmi.tests.scenes import technician_session
from testkit.hmi_rig import password_of, rig, wait_state

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        not CHROMIUM.exists(),
        reason=f"{CHROMIUM} absent: install Debian's chromium (apt-get install -y chromium)",
    ),
]


class _Texts(HTMLParser):
    """Text and attributes of every element that has an id."""

    VOID = {"input", "br", "img", "meta", "link", "hr"}

    def __init__(self) -> None:
        super().__init__()
        self.stack: list[str | None] = []
        self.text: dict[str, str] = {}
        self.attrs: dict[str, dict[str, str | None]] = {}
        self.classes: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        self.classes.append(a.get("class") or "")
        ident = a.get("id")
        if ident:
            self.text[ident] = ""
            self.attrs[ident] = a
        if tag in ("td", "th", "li", "div"):
            self.handle_data(" ")  # keep cells apart in the collected text
        if tag not in self.VOID:
            self.stack.append(ident)

    def handle_endtag(self, tag: str) -> None:
        if tag not in self.VOID and self.stack:
            self.stack.pop()

    def handle_data(self, data: str) -> None:
        for ident in self.stack:
            if ident:
                self.text[ident] += data


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def _answer_starting(prefix: str) -> str:
    return f"(t => t.startsWith({prefix!r}) && t)(document.getElementById('answer').textContent)"


def test_page_renders_the_live_state_and_a_screenshot(tmp_path: Path) -> None:
    async def scenario() -> None:
        async with rig() as r, DevToolsPage() as page:
            async with r.http.ws_connect(f"{r.base}/ws") as ws:
                await wait_state(ws, lambda s: s["gateway"]["state"] == "live")
                await technician_session(r)
                with r.gateway.lock:
                    r.gateway.fault_code = 1
                await wait_state(
                    ws, lambda s: s["status"]["fault"]["code"] == 1 and len(s["requests"]) == 2
                )
            await page.goto(f"{r.base}/")
            # before a login the page shows the login form and no state
            await page.wait_for(
                "document.readyState === 'complete'"
                " && document.body.classList.contains('logged-out')"
            )
            assert await page.js("getComputedStyle(document.querySelector('main')).display") == (
                "none"
            )
            assert await page.js("document.getElementById('mode').textContent") == "?"
            await page.login("ana", password_of("ana"))
            await page.wait_for(
                "document.getElementById('gateway').dataset.state === 'live'"
                " && document.querySelectorAll('#requests tbody tr').length === 2"
                " && document.getElementById('fault').textContent.startsWith('FAULT')"
                " && document.querySelectorAll('#audit tbody tr').length > 0"
            )
            dom = await page.js("document.documentElement.outerHTML")
            page_text = _Texts()
            page_text.feed(dom)
            t = page_text.text
            assert page_text.attrs["gateway"]["data-state"] == "live"
            assert t["gateway"].startswith("Gateway: live · status")
            assert page_text.attrs["link"]["data-state"] == "live"
            assert t["who"] == "ana (technician)"
            assert t["unit"] == "unit1"
            assert t["mode"] == "MANUAL"
            assert t["fault"] == "FAULT LATCHED: 1 FaultWatchdog — gateway heartbeat stopped"
            assert t["in-estop"] == "released (OK)"
            assert t["in-stopped"] == "stopped"
            assert t["clock-verdict"] == "good enough to fire"
            assert t["clock-offset"] == "-1234567.8 µs"
            assert t["clock-drift"] == "49.70 ppm"
            assert t["clock-unc"] == "± 18.5 µs"
            assert t["scan-time"] == "412 µs"
            lists = " ".join(t["lists"].split())
            assert "Front stamp rank 2 10 11 12 13 14 15 16" in lists
            assert "Sprayers 3 30 31 32 33 34 35 36" in lists
            assert sum(1 for c in page_text.classes if "tile" in c.split()) == 27
            assert "Cyl 17 · lane 8" in t["tiles-rear"]
            assert "Nozzle 8 · lane 8" in t["tiles-spray"]
            assert " ".join(t["cyl-4"].split()) == "Cyl 4 · lane 4 ON shots 104"
            assert page_text.attrs["cyl-4"]["class"] == "tile on"
            assert " ".join(t["cyl-0"].split()) == "Cyl 0 · lane 0 off shots 100"
            assert " ".join(t["noz-2"].split()) == "Nozzle 2 · lane 2 ON shots 120"
            assert t["act-reported"] == ""
            log = " ".join(t["requests"].split())
            assert "ana" in log and "ACCEPTED" in log and "REFUSED" in log
            assert "MrPulseOutOfBounds" in log
            assert t["fate-counts"] == "accepted 1 · late 1 · busy 1"
            audit = " ".join(t["audit"].split())
            assert "POST /api/cmd/manual" in audit and "POST /api/login" in audit
            # a technician sees the audit log, not the accounts
            assert "hidden" not in page_text.attrs["card-audit"]
            assert "hidden" in page_text.attrs["card-accounts"]

            shot = tmp_path / "hmi.png"
            await page.screenshot(shot, 1400, 1700)
            assert _png_size(shot) == (1400, 1700)
            assert shot.stat().st_size > 50_000  # a rendered page, not a blank one

    asyncio.run(scenario())


def test_a_technicians_check_sent_from_the_page_reaches_the_gateway_and_its_answer_shows() -> None:
    async def scenario() -> None:
        async with rig(login=None) as r, DevToolsPage() as page:
            await page.goto(f"{r.base}/")
            # a wrong password: not logged in, and the page says so
            await page.login("ana", "not-the-password")
            text = await page.wait_for(
                "(t => t.startsWith('NOT LOGGED IN') && t)"
                "(document.getElementById('login-answer').textContent)"
            )
            assert "wrong account or password" in text
            assert await page.js("document.body.classList.contains('logged-out')")

            await page.login("ana", password_of("ana"))
            await page.wait_for("document.getElementById('gateway').dataset.state === 'live'")
            # the session cookie is not readable by the page's scripts (HttpOnly)
            assert "hmi_session" not in await page.js("document.cookie")
            await page.js(
                """(() => {
                  const $ = (id) => document.getElementById(id);
                  $('m-kind').value = 'pulse_nozzle';
                  $('m-kind').dispatchEvent(new Event('change'));
                  $('m-index').value = '6';
                  $('m-pulse').value = '45';
                  $('manual-form').requestSubmit();
                })()"""
            )
            answer = await page.wait_for(_answer_starting("ACCEPTED"))
            assert "MrAccepted" in answer
            assert r.gateway.queries == [
                ("manual", {"kind": "pulse_nozzle", "index": 6, "pulse_ms": 45})
            ]
            # refused by the PLC's interlock, and the page says why
            with r.gateway.lock:
                r.gateway.machine_stopped = False
            await page.js("document.getElementById('manual-form').requestSubmit()")
            answer = await page.wait_for(_answer_starting("REFUSED"))
            assert "MrMachineMoving" in answer
            # the request log on the page has both, with the account that sent them
            log = await page.wait_for(
                "(t => t.includes('REFUSED') && t)(document.getElementById('requests').textContent)"
            )
            assert log.count("ana") == 2 and "ACCEPTED" in log
            # a technician may not acknowledge a fault: the button is disabled, and the server
            # refuses the request should the page send it anyway
            assert await page.js("document.getElementById('btn-ack').disabled")
            status = await page.js("api('/api/cmd/ack_fault', {}).then(r => r.status)")
            assert status == 403
            assert [q[0] for q in r.gateway.queries] == ["manual", "manual"]
            # the HMI server goes away: the page says so and greys the last values
            await r.server.stop()
            await page.wait_for("document.getElementById('link').dataset.state === 'lost'")
            assert await page.js("document.body.classList.contains('stale')")
            text = await page.js("document.getElementById('link').textContent")
            assert text == "Page: LOST the HMI server · reconnecting…"

    asyncio.run(scenario())


def test_a_viewer_sees_the_state_and_can_command_nothing() -> None:
    async def scenario() -> None:
        async with rig(login=None) as r, DevToolsPage() as page:
            await page.goto(f"{r.base}/")
            await page.login("vera", password_of("vera"))
            await page.wait_for(
                "document.getElementById('gateway').dataset.state === 'live'"
                " && document.getElementById('mode').textContent === 'MANUAL'"
            )
            assert await page.js("document.getElementById('who').textContent") == "vera (viewer)"
            for button in ("btn-send", "btn-manual", "btn-auto", "btn-ack", "btn-lead"):
                assert await page.js(f"document.getElementById('{button}').disabled"), button
            assert "technician" in await page.js(
                "document.getElementById('manual-role').textContent"
            )
            assert await page.js("document.getElementById('card-audit').hidden")
            # the form refuses in the page; the server refuses each command sent past the page,
            # with the viewer's own session and CSRF token
            await page.js("sendCommand('manual', {kind: 'pulse_nozzle', index: 1, pulse_ms: 20})")
            assert (await page.wait_for(_answer_starting("NOT SENT"))).endswith(
                "may not send manual."
            )
            statuses = await page.js(
                """Promise.all([
                  api('/api/cmd/manual', {payload: {kind: 'pulse_nozzle', index: 1, pulse_ms: 20}}),
                  api('/api/cmd/mode', {payload: {mode: 'auto'}}),
                  api('/api/cmd/ack_fault', {}),
                  api('/api/cmd/lead_times', {payload: {lead_time_us: [1, 1, 1]}}),
                  api('/api/accounts', {account: 'vera', role: 'admin'}),
                  fetch('/api/audit').then(r => ({status: r.status})),
                ]).then(rs => rs.map(r => r.status))"""
            )
            assert statuses == [403] * 6
            assert r.gateway.queries == []
            refused = [e for e in r.server.audit.recent if e["status"] == 403]
            assert {e["account"] for e in refused} == {"vera"}
            assert {e["action"] for e in refused} >= {
                "POST /api/cmd/manual",
                "POST /api/cmd/mode",
                "POST /api/cmd/ack_fault",
                "POST /api/accounts",
            }

    asyncio.run(scenario())


def test_a_rebinding_page_is_refused() -> None:
    # evil.test resolves to 127.0.0.1 in this Chromium: the browser thinks it is on evil.test,
    # same origin as anything there, but the HMI sees Host: evil.test and refuses
    async def scenario() -> None:
        async with rig(login=None) as r, DevToolsPage(map_host="evil.test") as page:
            port = r.server.port
            await page.goto(f"http://evil.test:{port}/")
            body = await page.wait_for("document.body && document.body.textContent")
            assert "is not in the allow-list" in body
            result = await page.js(
                """Promise.all([
                  fetch('/api/login', {method: 'POST', headers: {'Content-Type': 'application/json'},
                    body: JSON.stringify({account: 'ana', password: 'ana-password-1'})}),
                  fetch('/api/cmd/manual', {method: 'POST', headers: {'Content-Type': 'text/plain'},
                    body: JSON.stringify({payload: {kind: 'pulse_nozzle', index: 1, pulse_ms: 20}})}),
                  fetch('/api/state'),
                ]).then(rs => rs.map(r => r.status))"""
            )
            assert result == [403, 403, 403]
            assert r.gateway.queries == []
            refused = [e for e in r.server.audit.recent if e["status"] == 403]
            assert {e["action"] for e in refused} >= {
                "GET /",
                "POST /api/login",
                "POST /api/cmd/manual",
                "GET /api/state",
            }
            assert all(f"Host 'evil.test:{port}'" in e["detail"] for e in refused)
            assert len(refused) == len(r.server.audit.recent)  # nothing else came through
            assert len(r.server.sessions) == 0

    asyncio.run(scenario())
