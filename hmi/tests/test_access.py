"""Who may reach the HMI: the attacks of the hardening issue, each refused, logged, never sent.

The server's clock (``server._clock``) is frozen where a rate limit is counted, so the counts do
not depend on how fast this machine runs the requests.
"""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import aiohttp
import pytest

from hmi.access import (
    RateLimit,
    RateLimiter,
    SessionStore,
    host_allow_list,
    host_allowed,
    origin_allowed,
    take_all,
)
from hmi.accounts import (
    AccountsError,
    AccountStore,
    Role,
    hash_password,
    verify_password,
)
from hmi.server import CSRF_HEADER, HmiServer, HmiSettings
from testkit.hmi_rig import TEST_ST_DIR, password_of, rig, write_test_accounts

PULSE = {"payload": {"kind": "pulse_nozzle", "index": 3, "pulse_ms": 40}}


class FrozenClock:
    """The server's monotonic clock, stopped where it was; moved on by hand."""

    def __init__(self, t_s: float) -> None:
        self.t_s = t_s

    def __call__(self) -> float:
        return self.t_s


# --- the rules on their own ----------------------------------------------------------------


def test_host_and_origin_rules() -> None:
    allowed = host_allow_list("192.168.10.5", ("weeder.local",))
    assert allowed == {"127.0.0.1", "localhost", "::1", "192.168.10.5", "weeder.local"}
    assert host_allow_list("0.0.0.0") == {"127.0.0.1", "localhost", "::1"}
    for host in ("127.0.0.1:8080", "localhost", "[::1]:8080", "Weeder.Local:80"):
        assert host_allowed(host, allowed), host
    for host in (None, "", "evil.example:8080", "127.0.0.1.evil.example", "127.0.0.1:x"):
        assert not host_allowed(host, allowed), host

    host = "127.0.0.1:8080"
    assert origin_allowed("http://127.0.0.1:8080", host, allowed)
    assert origin_allowed("http://[::1]:8080", "[::1]:8080", allowed)
    assert origin_allowed("http://weeder.local", "weeder.local", allowed)
    assert origin_allowed("https://weeder.local", "weeder.local:443", allowed)
    for origin in (
        None,
        "null",  # a sandboxed frame, a file:// page
        "http://evil.example:8080",
        "http://127.0.0.1:8081",  # another port on the same machine is another site
        "http://localhost:8080",  # allowed, but not the Host this request was sent to
        "ftp://127.0.0.1:8080",
        "http://127.0.0.1:8080/page",
    ):
        assert not origin_allowed(origin, host, allowed), origin
    # DNS rebinding: the attacker's name in both headers, equal to each other, still refused
    assert not origin_allowed("http://evil.example:8080", "evil.example:8080", allowed)


def test_rate_limiter_buckets() -> None:
    lim = RateLimiter(RateLimit(rate_per_s=2.0, burst=3))
    for _ in range(3):
        assert lim.retry_after_s("a", 0.0) == 0.0
        lim.take("a", 0.0)
    assert lim.retry_after_s("a", 0.0) == pytest.approx(0.5)
    assert lim.retry_after_s("b", 0.0) == 0.0  # another key has its own bucket
    assert lim.retry_after_s("a", 0.5) == 0.0  # refilled one token in 0.5 s
    assert lim.retry_after_s("a", 100.0) == 0.0
    lim.take("a", 100.0)
    lim.take("a", 100.0)
    lim.take("a", 100.0)
    assert lim.retry_after_s("a", 100.0) > 0  # refill stops at the burst

    # take_all takes from every bucket or from none
    by_account, by_client = RateLimiter(RateLimit(1.0, 1)), RateLimiter(RateLimit(1.0, 2))
    assert take_all([(by_account, "ana"), (by_client, "1.2.3.4")], 0.0) == 0.0
    assert take_all([(by_account, "ana"), (by_client, "1.2.3.4")], 0.0) > 0
    assert by_client.retry_after_s("1.2.3.4", 0.0) == 0.0  # the refused one took nothing

    bounded = RateLimiter(RateLimit(1.0, 1), max_keys=2)
    for key in "xyz":
        bounded.take(key, 0.0)
    assert bounded.retry_after_s("x", 0.0) == 0.0  # forgotten (least recently used)
    assert bounded.retry_after_s("z", 0.0) > 0
    with pytest.raises(ValueError, match="rate_per_s > 0"):
        RateLimit(rate_per_s=0.0, burst=1)


def test_sessions_expire_idle_and_absolute() -> None:
    store = SessionStore(idle_s=10.0, max_age_s=25.0, max_sessions=2)
    s = store.create("ana", Role.TECHNICIAN, "127.0.0.1", 0.0)
    assert store.get(s.token, 9.0) is s
    assert store.get(s.token, 18.0) is s  # used at 9 s: idle counts from there
    assert store.get(s.token, 26.0) is None  # 25 s after login, however busy
    s = store.create("ana", Role.TECHNICIAN, "127.0.0.1", 30.0)
    assert store.get(s.token, 40.5) is None  # 10.5 s unused
    a = store.create("a", Role.VIEWER, "x", 50.0)
    b = store.create("b", Role.VIEWER, "x", 50.0)
    c = store.create("c", Role.VIEWER, "x", 50.0)
    assert store.get(a.token, 50.0) is None and store.get(c.token, 50.0) is c  # oldest dropped
    assert store.drop_account("b") == 1 and store.get(b.token, 50.0) is None
    assert store.get(None, 50.0) is None and store.get("forged", 50.0) is None
    assert a.csrf != a.token and len(a.token) >= 40


def test_accounts_file(tmp_path: Path) -> None:
    path = write_test_accounts(tmp_path / "accounts.toml")
    store = AccountStore.load(path)
    assert {n: a.role for n, a in store.accounts.items()} == {
        "vera": Role.VIEWER,
        "ana": Role.TECHNICIAN,
        "ada": Role.ADMIN,
    }
    assert verify_password(password_of("ana"), store.accounts["ana"].password_hash)
    assert not verify_password(password_of("ada"), store.accounts["ana"].password_hash)
    # two hashes of one password differ (salt)
    assert hash_password("same-password", n=2**4) != hash_password("same-password", n=2**4)
    with pytest.raises(AccountsError, match="10..1024 characters"):
        store.set("bob", Role.VIEWER, "short")
    with pytest.raises(AccountsError, match="account name"):
        store.set("bad.name", Role.VIEWER, "long-enough-password")
    with pytest.raises(AccountsError, match="last admin"):
        store.set("ada", Role.TECHNICIAN)
    with pytest.raises(AccountsError, match="last admin"):
        store.delete("ada")
    for text, needle in [
        ("[accounts.x]\nrole = 'admin'\n", "exactly the keys role and password"),
        (
            "[accounts.x]\nrole = 'root'\npassword = 'scrypt$2$1$1$AAAAAAAAAAA=$"
            + "A" * 24
            + "'\n",
            "role 'root'",
        ),
        ("[accounts.x]\nrole = 'admin'\npassword = 'plain'\n", "expected scrypt$"),
        (
            "[accounts.x]\nrole = 'admin'\npassword = 'scrypt$1048576$64$1$AAAAAAAAAAA=$"
            + "A" * 24
            + "'\n",
            "out of range",
        ),
        ("[other]\n", "unknown tables"),
        ("not toml [", "not TOML"),
    ]:
        path.write_text(text)
        with pytest.raises(AccountsError, match=needle.replace("$", r"\$")) as info:
            AccountStore.load(path)
        assert str(path) in str(info.value)
    with pytest.raises(AccountsError, match="python -m hmi adduser"):
        AccountStore.load(tmp_path / "absent.toml")


def test_server_needs_an_accounts_file() -> None:
    with pytest.raises(AccountsError, match="no accounts file"):
        HmiServer(HmiSettings(unit="unit1", lanes=9, st_dir=TEST_ST_DIR))


# --- the attacks, against the server ----------------------------------------------------------


def test_unauthenticated_requests_are_refused_and_audited(tmp_path: Path) -> None:
    audit_path = tmp_path / "audit.jsonl"

    async def scenario() -> None:
        async with rig(login=None, audit_log=audit_path) as r:
            # the issue's: unauthenticated MANUAL, fault acknowledge, valve pulse
            for name, body in [
                ("mode", {"payload": {"mode": "manual"}}),
                ("ack_fault", {}),
                ("manual", PULSE),
            ]:
                status, answer = await r.post(name, body)
                assert status == 401, answer
                assert answer["error"] == "not logged in"
            async with r.http.get(f"{r.base}/api/state") as resp:
                assert resp.status == 401
            with pytest.raises(aiohttp.WSServerHandshakeError) as info:
                await r.http.ws_connect(f"{r.base}/ws")
            assert info.value.status == 401
            # a forged cookie is no session
            r.http.cookie_jar.update_cookies({"hmi_session": "forged"})
            status, _ = await r.post("manual", PULSE)
            assert status == 401
            # the page itself loads (it shows the login form)
            async with r.http.get(f"{r.base}/") as resp:
                assert resp.status == 200
            assert r.gateway.queries == []
        entries = [json.loads(x) for x in audit_path.read_text().splitlines()]
        assert [e["action"] for e in entries] == [
            "POST /api/cmd/mode",
            "POST /api/cmd/ack_fault",
            "POST /api/cmd/manual",
            "GET /api/state",
            "GET /ws",
            "POST /api/cmd/manual",
        ]
        assert all(e["account"] is None and e["result"] == "refused" for e in entries)
        assert all(e["status"] == 401 and e["client"] == "127.0.0.1" for e in entries)

    asyncio.run(scenario())


def test_dns_rebinding_missing_origin_text_plain_and_csrf_are_refused() -> None:
    async def scenario() -> None:
        async with rig(login="ana") as r:
            port = r.server.port
            evil = f"evil.example:{port}"
            # DNS rebinding: the attacker's page, served from his name now resolving to the unit;
            # the browser sends his name as Host and as Origin, equal to each other
            status, answer = await r.post(
                "manual", PULSE, headers={"Host": evil, "Origin": f"http://{evil}"}
            )
            assert status == 403 and "allow-list" in answer["error"]
            async with r.http.get(f"{r.base}/api/state", headers={"Host": evil}) as resp:
                assert resp.status == 403
            async with r.http.get(f"{r.base}/", headers={"Host": evil}) as resp:
                assert resp.status == 403  # not even the page
            # no Origin at all (curl, a script, an old form post)
            status, answer = await r.post("manual", PULSE, headers={"Origin": None})
            assert status == 403 and "without Origin" in answer["error"]
            # another site's Origin
            status, _ = await r.post("manual", PULSE, headers={"Origin": "http://evil.example"})
            assert status == 403
            # text/plain (what a cross-site form or a simple fetch can send without preflight)
            status, answer = await r.post("manual", PULSE, headers={"Content-Type": "text/plain"})
            assert status == 415 and "expected application/json" in answer["error"]
            status, _ = await r.post(
                "manual", PULSE, headers={"Content-Type": "application/x-www-form-urlencoded"}
            )
            assert status == 415
            # no CSRF token, a wrong one
            status, answer = await r.post("manual", PULSE, headers={CSRF_HEADER: None})
            assert status == 403 and CSRF_HEADER in answer["error"]
            status, _ = await r.post("manual", PULSE, headers={CSRF_HEADER: "x" * 43})
            assert status == 403
            # a cross-site WebSocket (the browser sends the cookie and the other site's Origin)
            with pytest.raises(aiohttp.WSServerHandshakeError) as info:
                await r.http.ws_connect(f"{r.base}/ws", headers={"Origin": "http://evil.example"})
            assert info.value.status == 403
            assert r.gateway.queries == []
            refusals = [e for e in r.server.audit.recent if e["status"] in (403, 415)]
            assert len(refusals) == 10
            assert {e["account"] for e in refusals} == {"ana"}
            # all of it right: sent
            status, answer = await r.post("manual", PULSE)
            assert status == 200 and answer["outcome"] == "accepted"
            assert len(r.gateway.queries) == 1

    asyncio.run(scenario())


def test_the_allow_list_takes_the_names_of_the_unit_file() -> None:
    async def scenario() -> None:
        async with rig(login=None, allowed_hosts=("weeder.local",)) as r:
            host = f"weeder.local:{r.server.port}"
            h = {"Host": host, "Origin": f"http://{host}"}
            status, answer = await r.raw_post(
                "/api/login", {"account": "ana", "password": password_of("ana")}, headers=h
            )
            assert status == 200, answer
            r.csrf = answer["csrf"]
            status, answer = await r.post("manual", PULSE, headers=h)
            assert status == 200 and answer["outcome"] == "accepted"

    asyncio.run(scenario())


def test_200_manual_requests_in_a_burst_10_are_sent_the_rest_429() -> None:
    async def scenario() -> None:
        async with rig(login="ana") as r:
            clock = FrozenClock(r.server._clock())
            r.server._clock = clock
            results = await asyncio.gather(*(r.post("manual", PULSE) for _ in range(200)))
            statuses = [s for s, _ in results]
            assert statuses.count(200) == 10 and statuses.count(429) == 190
            assert len(r.gateway.queries) == 10
            limited = [a for s, a in results if s == 429]
            assert all(a["outcome"] == "rate-limited" for a in limited)
            entries = [e for e in r.server.audit.recent if e["result"] == "rate-limited"]
            assert len(entries) == 190 and {e["account"] for e in entries} == {"ana"}
            # two per second come back
            clock.t_s += 1.0
            statuses = [s for s, _ in [await r.post("manual", PULSE) for _ in range(3)]]
            assert statuses == [200, 200, 429]
            async with r.http.post(
                f"{r.base}/api/cmd/manual",
                data=json.dumps(PULSE),
                headers={
                    "Content-Type": "application/json",
                    "Origin": r.base,
                    CSRF_HEADER: r.csrf or "",
                },
            ) as resp:
                assert resp.status == 429 and int(resp.headers["Retry-After"]) >= 1

    asyncio.run(scenario())


def test_the_command_limit_is_per_account_and_per_client() -> None:
    async def scenario() -> None:
        async with rig(login="ana", cmd_limit=RateLimit(rate_per_s=1.0, burst=2)) as r:
            r.server._clock = FrozenClock(r.server._clock())
            assert [(await r.post("manual", PULSE))[0] for _ in range(3)] == [200, 200, 429]
            # another account from the same client: the client's bucket is empty
            status, _ = await r.login("ada")
            assert status == 200
            assert (await r.post("manual", PULSE))[0] == 429
            # ana from another address (127.0.0.2 is loopback too): ana's bucket is empty
            connector = aiohttp.TCPConnector(local_addr=("127.0.0.2", 0))
            async with aiohttp.ClientSession(
                connector=connector, cookie_jar=aiohttp.CookieJar(unsafe=True)
            ) as other:
                r2 = type(r)(r.server, r.gateway, other)
                assert (await r2.login("ana"))[0] == 200
                assert (await r2.post("manual", PULSE))[0] == 429
                assert (await r2.login("ada"))[0] == 200  # ada, elsewhere: both buckets full
                assert (await r2.post("manual", PULSE))[0] == 200
            assert len(r.gateway.queries) == 3

    asyncio.run(scenario())


def test_login_is_throttled_and_never_logs_the_typed_name() -> None:
    async def scenario() -> None:
        async with rig(login=None) as r:
            clock = FrozenClock(r.server._clock())
            r.server._clock = clock
            # per account name: 5 failures, then refused without checking the password
            for _ in range(5):
                status, _ = await r.login("ada", "guess-password")
                assert status == 401
            clock.t_s += 30.0  # the client's bucket refills (1 per 5 s), ada's not yet (1/min)
            status, answer = await r.login("ada")  # even the right password
            assert status == 429 and "failed logins of this account" in answer["reason"]
            clock.t_s += 60.0
            assert (await r.login("ada"))[0] == 200
            r.http.cookie_jar.clear()  # a client without a session again

            # per client: 5 attempts at once, whichever names
            clock.t_s += 100.0
            for name in ("n1", "n2", "n3", "n4", "n5"):
                assert (await r.login(name, "guess-password"))[0] == 401
            status, answer = await r.login("ana")
            assert status == 429 and "login attempts from this client" in answer["reason"]

            logins = [e for e in r.server.audit.recent if e["action"] == "POST /api/login"]
            dumped = json.dumps(logins)
            for typed in ("n1", "n5", "guess-password", password_of("ada")):
                assert typed not in dumped
            failed = [e for e in logins if e["result"] == "failed"]
            assert len(failed) == 10 and all(e["account"] is None for e in failed)
            ok = [e for e in logins if e["result"] == "ok"]
            assert [e["account"] for e in ok] == ["ada"]

    asyncio.run(scenario())


def test_the_cookie_logout_and_the_session_lifetime() -> None:
    async def scenario() -> None:
        async with rig(login=None, session_idle_s=60.0) as r:
            clock = FrozenClock(r.server._clock())
            r.server._clock = clock
            body = json.dumps({"account": "ana", "password": password_of("ana")})
            headers = {"Content-Type": "application/json", "Origin": r.base}
            async with r.http.post(f"{r.base}/api/login", data=body, headers=headers) as resp:
                assert resp.status == 200
                cookie = resp.headers["Set-Cookie"]
                session = await resp.json()
            assert "HttpOnly" in cookie and "SameSite=Strict" in cookie and "Path=/" in cookie
            assert "Secure" not in cookie  # plain HTTP on the machine; cookie_secure behind TLS
            assert session["role"] == "technician" and session["may"] == ["manual", "mode"]
            r.csrf = session["csrf"]
            async with r.http.get(f"{r.base}/api/session") as resp:
                assert resp.status == 200 and (await resp.json())["account"] == "ana"
                assert resp.headers["Cache-Control"] == "no-store"
                assert resp.headers["X-Frame-Options"] == "DENY"
                assert "frame-ancestors 'none'" in resp.headers["Content-Security-Policy"]
            assert (await r.post("manual", PULSE))[0] == 200
            # unused for longer than session_idle_s: over
            clock.t_s += 61.0
            assert (await r.post("manual", PULSE))[0] == 401
            assert (await r.login("ana"))[0] == 200
            # an open WebSocket ends with its session
            async with r.http.ws_connect(f"{r.base}/ws") as ws:
                first = await ws.receive_json()
                assert first["type"] == "state"
                status, _ = await r.raw_post("/api/logout", {})
                assert status == 200
                async with asyncio.timeout(15):
                    while (await ws.receive()).type == aiohttp.WSMsgType.TEXT:
                        pass
                assert ws.close_code == 4401
            assert (await r.post("manual", PULSE))[0] == 401
            assert len(r.server.sessions) == 0

    asyncio.run(scenario())


def test_admin_manages_accounts_and_roles_take_effect_at_once() -> None:
    async def scenario() -> None:
        async with rig(login="ada") as r:
            status, answer = await r.raw_post(
                "/api/accounts",
                {"account": "bob", "role": "technician", "password": "bobs-password-1"},
            )
            assert status == 200, answer
            assert {"account": "bob", "role": "technician"} in answer["accounts"]
            stored = AccountStore.load(r.server.settings.accounts).accounts["bob"]
            assert stored.role is Role.TECHNICIAN
            assert verify_password("bobs-password-1", stored.password_hash)

            # bob logs in elsewhere and runs a check
            async with aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True)) as h:
                bob = type(r)(r.server, r.gateway, h)
                assert (await bob.login("bob", "bobs-password-1"))[0] == 200
                assert (await bob.post("manual", PULSE))[0] == 200
                # made a viewer: his session ends, a new one may not command
                status, _ = await r.raw_post("/api/accounts", {"account": "bob", "role": "viewer"})
                assert status == 200
                assert (await bob.post("manual", PULSE))[0] == 401
                assert (await bob.login("bob", "bobs-password-1"))[0] == 200
                assert (await bob.post("manual", PULSE))[0] == 403
                # a viewer may not manage accounts
                status, _ = await bob.raw_post("/api/accounts", {"account": "bob", "role": "admin"})
                assert status == 403
                # deleted: gone
                status, _ = await r.raw_post("/api/accounts", {"account": "bob", "delete": True})
                assert status == 200
                assert (await bob.login("bob", "bobs-password-1"))[0] == 401
            for body, needle in [
                ({"account": "ada", "delete": True}, "last admin"),
                ({"account": "x", "role": "viewer"}, "needs a password"),
                ({"account": "x", "role": "boss", "password": "long-enough-1"}, "role 'boss'"),
                ({"account": "x y", "role": "viewer", "password": "long-enough-1"}, "name"),
                ({"account": "x", "role": "viewer", "password": "short"}, "10..1024"),
                ({"role": "viewer"}, "body"),
            ]:
                status, answer = await r.raw_post("/api/accounts", body)
                assert status == 400 and needle in answer["error"], (body, answer)
            assert "bob" not in AccountStore.load(r.server.settings.accounts).accounts
            details = [e["detail"] for e in r.server.audit.recent if e["account"] == "ada"]
            assert "account bob deleted; 1 sessions ended" in details

    asyncio.run(scenario())


def test_roles_of_the_commands() -> None:
    async def scenario() -> None:
        async with rig(login="ana", cmd_limit=RateLimit(100.0, 100)) as r:
            mode = {"payload": {"mode": "manual"}}
            lead = {"payload": {"lead_time_us": [8000, 8000, 5000]}}
            assert (await r.post("manual", PULSE))[0] == 200
            assert (await r.post("mode", mode))[0] == 200
            assert (await r.post("ack_fault", {}))[0] == 403
            assert (await r.post("lead_times", lead))[0] == 403
            async with r.http.get(f"{r.base}/api/audit") as resp:
                assert resp.status == 200
                entries = (await resp.json())["entries"]
            assert entries[0]["action"] == "POST /api/cmd/lead_times"
            assert entries[0]["result"] == "refused" and entries[0]["account"] == "ana"
            async with r.http.get(f"{r.base}/api/accounts") as resp:
                assert resp.status == 403
            assert (await r.login("vera"))[0] == 200
            for name, body in [("manual", PULSE), ("mode", mode), ("ack_fault", {})]:
                assert (await r.post(name, body))[0] == 403
            async with r.http.get(f"{r.base}/api/audit") as resp:
                assert resp.status == 403
            async with r.http.get(f"{r.base}/api/state") as resp:
                assert resp.status == 200  # a viewer sees
            assert (await r.login("ada"))[0] == 200
            assert (await r.post("ack_fault", {}))[0] == 200
            assert (await r.post("lead_times", lead))[0] == 200
            assert [q[0] for q in r.gateway.queries] == [
                "manual",
                "mode",
                "ack_fault",
                "lead_times",
            ]

    asyncio.run(scenario())
