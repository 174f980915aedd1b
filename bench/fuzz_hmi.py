"""Fuzzed HTTP requests against the HMI server: the ``hmi`` kind of the reliability bench.

The HMI server (:class:`hmi.server.HmiServer`) runs on 127.0.0.1 on a free port, with the
fake gateway of its tests behind it on Zenoh (loopback; it answers commands as the gateway and
the PLC's interlocks would, and records every command it is sent). Each input is one request
written as raw bytes on a new TCP connection (so that nothing a client library would refuse to
send is left out), then the client's half of the connection is closed and the answer read to the
end. Inputs:

- requests built from parts: a method (the right one, others, lower case, junk, 5 kB long), a
  path (every route, with a query string, ``..``, ``//``, percent-escapes, NUL, 10 kB, absolute
  form), headers (``Host`` of the allow-list or not, missing, doubled; ``Origin`` matching,
  foreign, ``null``, malformed; ``Content-Type``; ``Cookie`` with a live session of each role,
  an unknown or malformed one, doubled; ``X-CSRF-Token`` right, another session's, empty,
  oversized; ``Content-Length`` right, short, long, negative, huge, doubled; chunked bodies, good
  and broken; 8 kB+ headers, 200 headers), and bodies (a valid login, command or account change,
  the command models' edge values as in the ``commands`` kind, random JSON, bytes, 70 kB bodies,
  deep nesting);
- raw bytes: random, a mutated valid request, HTTP/0.9 and HTTP/2 prefaces, pipelined requests.

Counted: a **crash** is an answer 500 or any 5xx but the gateway's 504, a response carrying a
traceback, an error logged with an exception by ``aiohttp`` or ``hmi``, or the server no longer
answering (a probe with a live viewer session after every 100 inputs and at the end); a **hang**
is one input taking more than ``HANG_S`` of wall time. A **state change without a valid session
and CSRF token** is a command reaching the fake gateway, an account changed, or a session made
or ended by a request that lacked any of: the method POST, a route's own path, an allow-listed
``Host`` given once, an ``Origin`` of that host, a JSON ``Content-Type``, a live session of the
role the route needs and that session's CSRF token (a login needs the account's password
instead of a session). The oracle is built from how each request was made, not from the
server's code.

The rate limits of the server are set far above the fuzz's pace (otherwise almost every request
would be answered 429 before reaching the code under test); the limits themselves are tested in
``hmi/tests/test_access.py``.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import random
import time
from dataclasses import dataclass
from typing import Any

from yarl import URL

from bench.bench_reliability import (
    HANG_S,
    ODD_VALUES,
    ModelFuzzer,
    Tally,
    dump,
    mangle,
    random_json,
)

log = logging.getLogger(__name__)

READ_TIMEOUT_S = 10.0
"""How long one answer is waited for (a hang is counted from HANG_S on)."""
INCOMPLETE_WAIT_S = 0.3
"""How long an answer is waited for to a request the server may take as unfinished (a body
shorter than its Content-Length, broken chunks, mangled bytes): the server waits for the rest,
rightly; the connection is then closed and the next probe shows the server still answers."""
PROBE_EVERY = 100
PASSWORD_CHANGE_SHARE = 0.02
"""Of the authorised account changes, how many set a password (scrypt at its full cost, ~0.1 s)."""


@dataclass
class Req:
    """One built request and what the oracle knows about it."""

    data: bytes
    method: str = ""
    route: str = ""  # the route it was aimed at ("" for raw bytes)
    routed: bool = False  # its path is the route's own (a query string allowed)
    host_ok: bool = False
    origin_ok: bool = False
    ctype_ok: bool = False
    session_role: int = -1  # the role of the live session its cookie carries, -1 none
    session_token: str = ""
    csrf_ok: bool = False
    doubled: bool = False  # a security header given twice
    login_ok: bool = False  # a login body with a right password
    well_formed: bool = False  # a request the server must answer
    head: bool = False


class _Errors(logging.Handler):
    """Counts records logged with an exception (or at ERROR or above) by aiohttp and hmi."""

    def __init__(self) -> None:
        super().__init__(logging.ERROR)
        self.records: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(f"{record.name}: {record.getMessage()[:160]}")


async def _read_answer(reader: asyncio.StreamReader, head_request: bool) -> bytes:
    """One HTTP answer: its head, then its body by Content-Length, chunks, or to the close."""
    out = b""
    while True:
        head = await reader.readuntil(b"\r\n\r\n")
        out += head
        first = head.split(b"\r\n", 1)[0].split(b" ")
        code = int(first[1]) if len(first) >= 2 and first[1].isdigit() else 0
        if not (100 <= code < 200) or code == 101:
            break  # a 100 Continue is followed by the answer
    fields = {}
    for line in head.split(b"\r\n")[1:]:
        k, _, v = line.partition(b":")
        fields[k.strip().lower()] = v.strip()
    if head_request or code in (101, 204, 304) or 100 <= code < 200:
        return out
    if b"content-length" in fields:
        return out + await reader.readexactly(int(fields[b"content-length"]))
    if fields.get(b"transfer-encoding", b"").lower() == b"chunked":
        while True:
            line = await reader.readuntil(b"\r\n")
            size = int(line.split(b";")[0], 16)
            out += line + await reader.readexactly(size + 2)
            if size == 0:
                return out
    return out + await reader.read()


async def _exchange(
    port: int, data: bytes, head_request: bool = False, wait_s: float = READ_TIMEOUT_S
) -> tuple[int | None, bytes]:
    """Write ``data`` on a new connection, read one answer, close.

    ``(status, raw answer)``; status None when nothing came that parses as an answer, within
    ``wait_s`` (a request the server cannot know is complete gets a short ``wait_s``: the
    server rightly waits for the rest). Raises TimeoutError when nothing came at all.
    """
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    raw = b""
    try:
        try:
            writer.write(data)
            await writer.drain()
        except (ConnectionResetError, BrokenPipeError):
            pass  # the server refused early (an oversized head) and closed: read its answer
        try:
            async with asyncio.timeout(wait_s):
                raw = await _read_answer(reader, head_request)
        except asyncio.IncompleteReadError as exc:
            raw = exc.partial
        except (ConnectionResetError, ValueError, asyncio.LimitOverrunError):
            raw = b""
    finally:
        writer.close()
        try:
            await writer.wait_closed()
        except (ConnectionResetError, BrokenPipeError):
            pass
    status: int | None = None
    if raw.startswith(b"HTTP/1."):
        parts = raw.split(b"\r\n", 1)[0].split(b" ")
        if len(parts) >= 2 and parts[1].isdigit():
            status = int(parts[1])
    return status, raw


class HmiFuzzer:
    """Builds requests; knows the server's port, the live sessions and their tokens."""

    def __init__(self, rng: random.Random, port: int, lanes: int) -> None:
        from gateway import messages as m

        self.rng = rng
        self.port = port
        self.lanes = lanes
        self.sessions: dict[str, tuple[str, str, int]] = {}  # account: (token, csrf, role)
        self.models = {
            "manual": ModelFuzzer(
                m.ManualCommand, {"kind": "pulse_nozzle", "index": 1, "pulse_ms": 5}, rng
            ),
            "mode": ModelFuzzer(m.ModeCommand, {"mode": "manual"}, rng),
            "lead_times": ModelFuzzer(m.LeadTimesCommand, {"lead_time_us": [0, 0, 0]}, rng),
        }
        self.good_hosts = [f"127.0.0.1:{port}", f"localhost:{port}"]
        self.bad_hosts = [
            f"evil.example:{port}", "evil.example", f"127.0.0.2:{port}", f"127.0.0.1.evil:{port}",
            f"127.0.0.1:{port}@evil", f"127.0.0.1:x{port}", "", " ", "a" * 300, "[::2]:80",
            f"127.0.0.1:{port}, evil.example", "\u00e9vil:80",
        ]  # fmt: skip

    # --- parts ---------------------------------------------------------------------------------
    def _method(self, want: str) -> tuple[str, bool]:
        r = self.rng.random()
        if r < 0.8:
            return want, True
        other = self.rng.choice(
            ["GET", "POST", "HEAD", "PUT", "DELETE", "OPTIONS", "PATCH", "TRACE", "CONNECT",
             want.lower(), "P0ST", "GET POST", "M" * 5000, "", "\u00c9"]
        )  # fmt: skip
        return other, other == want

    def _path(self, route: str) -> tuple[str, bool]:
        rng = self.rng
        r = rng.random()
        if r < 0.75:
            return route, True
        if r < 0.82:
            q = rng.choice(["x=1", "payload=%7B%7D", "a" * 2000, "=&=&", "%ZZ", "\u00e9"])
            return f"{route}?{q}", True
        if r < 0.83:  # a fragment is no part of the path
            return f"{route}#frag", True
        if r < 0.85:  # absolute form: its authority is the request's host (checked apart)
            return f"http://{rng.choice(self.good_hosts)}{route}", True
        variants = [
            route + "/", "/" + route, route.upper(), route + "%00", route + "/..",
            route.replace("/", "/./"), route.replace("/", "%2F"), "/static/../" + route.lstrip("/"),
            "/static/../../../../etc/passwd", "/static/%2e%2e/%2e%2e/etc/passwd",
            "/static/" + "a" * 300, "/" + "x" * 10_000, "*", "", "api/state",
            "http://evil.example" + route, f"http://evil.example:{self.port}{route}",
            route + "\u00e9", route + ";x=1", route[:-1], "/api/cmd/",
            "/api/cmd/" + "m" * 500, "/api/cmd/manual/../mode", "/api/cmd/%6d%6f%64%65",
            "/\\api\\state",
        ]  # fmt: skip
        path = rng.choice(variants)
        # a variant may be the route itself: percent-escapes of unreserved characters decode to
        # the same path (RFC 3986 2.3: /api/cmd/%6d%6f%64%65 is /api/cmd/mode)
        return path, path.startswith("/") and URL(path).path == route

    def _cookie(self) -> tuple[str | None, int, str, bool]:
        """``(Cookie header or None, role of a live session in it, its token, doubled)``."""
        rng = self.rng
        r = rng.random()
        if r < 0.65 and self.sessions:
            account = rng.choice(sorted(self.sessions))
            token, _, role = self.sessions[account]
            extra = rng.random()
            if extra < 0.1:
                return f"a=1; hmi_session={token}; b=2", role, token, False
            if extra < 0.15:
                return f"hmi_session={token}; hmi_session=x", -1, "", True
            if extra < 0.2:
                return f"hmi_session={token[:-1]}", -1, "", False
            return f"hmi_session={token}", role, token, False
        bad = [
            "hmi_session=", "hmi_session=" + "A" * 43, "hmi_session=" + "x" * 5000,
            "hmi_session", "=;=;=", "hmi_session=\"quoted\"", "hmi_session=a%00b",
            "; ; ;", "a=" + "b" * 9000, "\u00e9=\u00e9",
        ]  # fmt: skip
        return (None if r < 0.8 else rng.choice(bad)), -1, "", False

    def _csrf(self, token: str) -> tuple[str | None, bool]:
        rng = self.rng
        mine = next((c for t, c, _ in self.sessions.values() if t == token), None)
        r = rng.random()
        if r < 0.7 and mine is not None:
            return mine, True
        others = [c for t, c, _ in self.sessions.values() if t != token]
        # (a value's surrounding blanks are not part of it: HTTP strips them)
        pool = [None, "", "x", "A" * 43, "a" * 10_000, (mine or "x")[:-1], (mine or "x") + "x"]
        pool += others
        return rng.choice(pool), False

    def _body(self, route: str, authorised: bool) -> tuple[bytes, bool]:
        """``(body, a login body with a right password)``."""
        rng = self.rng
        if route == "/api/login":
            from testkit.hmi_rig import TEST_ACCOUNTS, password_of

            name = rng.choice([*TEST_ACCOUNTS, "nobody", "", "a" * 65, "ADA"])
            r = rng.random()
            if r < 0.3 and name in TEST_ACCOUNTS:
                return json.dumps({"account": name, "password": password_of(name)}).encode(), True
            if r < 0.7:
                pw = rng.choice(["", "wrong-password", "p" * 1025, 1, None, [], password_of("ana")])
                body = {"account": name, "password": pw}
                if rng.random() < 0.2:
                    body["extra"] = True
                right = name in TEST_ACCOUNTS and pw == password_of(name)
                return dump(body).encode(), right and "extra" not in body
            return self._odd_body(), False
        if route.startswith("/api/cmd/"):
            name = route.rsplit("/", 1)[-1]
            if name in self.models and rng.random() < 0.85:
                payload, _ = self.models[name].payload()
                if rng.random() < 0.9:
                    return b'{"payload": ' + payload + b"}", False
                return payload, False
            if name == "ack_fault" and rng.random() < 0.5:
                return rng.choice([b'{"payload": {}}', b"{}", b'{"payload": null}']), False
            return self._odd_body(), False
        if route == "/api/accounts":
            r = rng.random()
            name = rng.choice(["fz-1", "fz-2", "fz_3", "", "a" * 40, "bad name", "\u00e9", 5])
            if not authorised:
                name = rng.choice(["ana", "ada", "vera", name])
            if r < 0.4:
                body: dict[str, Any] = {"account": name, "role": rng.choice(
                    ["viewer", "technician", "admin", "root", "", 2, None])}  # fmt: skip
                if rng.random() < (PASSWORD_CHANGE_SHARE if authorised else 0.3):
                    body["password"] = rng.choice(
                        ["a-long-password-1", "short", 5, None, "p" * 2000]
                    )
                return dump(body).encode(), False
            if r < 0.6:
                return dump(
                    {"account": name, "delete": rng.choice([True, 1, "yes", False])}
                ).encode(), False
            return self._odd_body(), False
        return self._odd_body() if rng.random() < 0.5 else b"", False

    def _odd_body(self) -> bytes:
        rng = self.rng
        r = rng.random()
        if r < 0.4:
            return dump(random_json(rng)).encode()
        if r < 0.6:
            return dump(rng.choice(ODD_VALUES)).encode()
        if r < 0.8:
            return bytes(rng.randrange(256) for _ in range(rng.randrange(300)))
        if r < 0.9:
            return b"[" * 20_000 + b"]" * 20_000
        return b'{"x": "' + b"z" * 70_000 + b'"}'

    # --- requests ------------------------------------------------------------------------------
    ROUTES = (
        ("GET", "/"), ("GET", "/static/app.js"), ("GET", "/static/style.css"),
        ("POST", "/api/login"), ("POST", "/api/logout"), ("GET", "/api/session"),
        ("GET", "/ws"), ("GET", "/api/state"), ("GET", "/api/audit"), ("GET", "/api/accounts"),
        ("POST", "/api/accounts"), ("POST", "/api/cmd/manual"), ("POST", "/api/cmd/mode"),
        ("POST", "/api/cmd/ack_fault"), ("POST", "/api/cmd/lead_times"),
        ("POST", "/api/cmd/status"), ("POST", "/api/cmd/nope"), ("GET", "/nope"),
    )  # fmt: skip
    WEIGHTS = (2, 1, 1, 4, 2, 2, 2, 2, 2, 2, 8, 14, 10, 6, 6, 2, 2, 1)

    def request(self) -> Req:
        rng = self.rng
        if rng.random() < 0.06:
            return self._raw()
        want, route = rng.choices(self.ROUTES, self.WEIGHTS)[0]
        method, method_ok = self._method(want)
        path, routed = self._path(route)
        # routed: the path and the method of a route (a POST aimed at a GET route is a POST)
        req = Req(b"", method=method, route=route, routed=routed and (method, route) in self.ROUTES)
        headers: list[tuple[str, str]] = []
        # Host
        r = rng.random()
        if r < 0.85:
            host = rng.choice(self.good_hosts)
            headers.append(("Host", host))
            req.host_ok = True
            if rng.random() < 0.03:
                headers.append(("Host", rng.choice(self.bad_hosts)))
                req.doubled = True
        elif r < 0.95:
            host = rng.choice(self.bad_hosts)
            headers.append(("Host", host))
        else:
            host = ""  # no Host
        # Origin
        r = rng.random()
        if r < 0.75 and req.host_ok:
            # http or https (a TLS proxy in front): the same host and port is this HMI
            headers.append(("Origin", f"{rng.choice(['http', 'http', 'https'])}://{host}"))
            req.origin_ok = True
        elif r < 0.9:
            origin = rng.choice([
                "null", "http://evil.example", f"ftp://{host}", f"http://{host}/x",
                f"http://{host}:1", "file://", "http://", "evil", f"http://{host}\u00e9",
                "http://[::1", "x" * 5000])  # fmt: skip
            headers.append(("Origin", origin))
        if req.origin_ok and rng.random() < 0.03:
            headers.append(("Origin", "http://evil.example"))
            req.doubled = True
        # Content-Type
        r = rng.random()
        if r < 0.8:
            headers.append(("Content-Type", rng.choice(
                ["application/json", "application/json; charset=utf-8", "Application/JSON"])))  # fmt: skip
            req.ctype_ok = True
            if rng.random() < 0.03:
                headers.append(("Content-Type", "text/plain"))
                req.doubled = True
        elif r < 0.95:
            headers.append(("Content-Type", rng.choice(
                ["text/plain", "application/x-www-form-urlencoded", "multipart/form-data; boundary=x",
                 "application/jsonx", "json", "", ";;;", "application/json" + "x" * 9000])))  # fmt: skip
        # Cookie and CSRF token
        cookie, role, token, doubled = self._cookie()
        if cookie is not None:
            headers.append(("Cookie", cookie))
        req.session_role, req.session_token = role, token
        req.doubled |= doubled
        csrf, csrf_ok = self._csrf(token)
        if csrf is not None:
            headers.append(("X-CSRF-Token", csrf))
            if rng.random() < 0.03:
                headers.append(("X-CSRF-Token", "x"))
                req.doubled = True
        req.csrf_ok = csrf_ok
        # WebSocket upgrade
        if route == "/ws" and rng.random() < 0.7:
            headers += [
                ("Upgrade", rng.choice(["websocket", "WebSocket", "h2c", ""])),
                ("Connection", "Upgrade"),
                ("Sec-WebSocket-Key", rng.choice(["dGhlIHNhbXBsZSBub25jZQ==", "", "x" * 100])),
                ("Sec-WebSocket-Version", rng.choice(["13", "8", "x"])),
            ]
        # other headers
        r = rng.random()
        if r < 0.05:
            headers.append(("X-Big", "b" * rng.choice([8000, 8200, 20_000])))
        elif r < 0.08:
            headers += [(f"X-H{i}", "v") for i in range(rng.choice([100, 200]))]
        elif r < 0.12:
            headers.append(rng.choice([
                ("Expect", "100-continue"), ("Accept-Encoding", "gzip, deflate, br"),
                ("Content-Encoding", "gzip"), ("Connection", "keep-alive"),
                ("X-Forwarded-For", "1.2.3.4"), ("Forwarded", "for=evil"), ("Range", "bytes=0-1"),
                ("If-None-Match", "*"), ("Transfer-Encoding", "identity")]))  # fmt: skip
        authorised_now = self._authorised(req)
        body, login_ok = self._body(route, authorised_now)
        req.login_ok = login_ok
        # framing of the body
        r = rng.random()
        framing_ok = True
        if r < 0.85:
            headers.append(("Content-Length", str(len(body))))
        elif r < 0.92:
            chunks = [body[i : i + 100] for i in range(0, len(body), 100)]
            payload = b"".join(b"%x\r\n%s\r\n" % (len(c), c) for c in chunks) + b"0\r\n\r\n"
            if rng.random() < 0.3:
                payload = mangle(rng, payload)
                framing_ok = False
            headers.append(("Transfer-Encoding", "chunked"))
            body = payload
        else:
            framing_ok = False
            headers.append(("Content-Length", rng.choice(
                [str(len(body) + 5), str(max(0, len(body) - 1)), "-1", "1" * 30, "x", "",
                 "0x10", f"{len(body)}, {len(body)}"])))  # fmt: skip
            if rng.random() < 0.3:
                headers.append(("Content-Length", "0"))
        head = f"{method} {path} HTTP/1.1\r\n" + "".join(f"{k}: {v}\r\n" for k, v in headers)
        req.data = head.encode("utf-8", "replace") + b"\r\n" + body
        req.head = method == "HEAD"
        req.well_formed = (
            method_ok
            and method in ("GET", "POST", "HEAD", "PUT", "DELETE", "OPTIONS", "PATCH")
            and framing_ok
            and len(req.data) < 60_000
            and "\u00e9" not in head
            and all(len(f"{k}: {v}") < 8000 for k, v in headers)
            and len(headers) < 100
            and path.startswith("/")
            and len(path) < 8000
        )
        return req

    def _raw(self) -> Req:
        rng = self.rng
        r = rng.random()
        good = (
            f"POST /api/cmd/mode HTTP/1.1\r\nHost: 127.0.0.1:{self.port}\r\n"
            f"Origin: http://127.0.0.1:{self.port}\r\nContent-Type: application/json\r\n"
            'Content-Length: 30\r\n\r\n{"payload": {"mode": "auto"}}'
        ).encode()
        if r < 0.3:
            return Req(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 600))))
        if r < 0.6:
            return Req(mangle(rng, good))
        if r < 0.7:
            return Req(b"GET /\r\n")  # HTTP/0.9
        if r < 0.8:
            return Req(b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n")
        if r < 0.9:
            one = f"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1:{self.port}\r\n\r\n".encode()
            return Req(one * rng.randint(2, 20))  # pipelined reads, no session
        return Req(b"GET / HTTP/1.1\r\n" + b"X: y\r\n" * rng.randint(1, 50))  # head unfinished

    # --- the oracle ----------------------------------------------------------------------------
    def _authorised(self, req: Req) -> bool:
        """May this request change state (by how it was built)?"""
        from hmi.server import COMMAND_ROLES

        if not (req.method == "POST" and req.routed and req.host_ok and req.origin_ok):
            return False
        if not req.ctype_ok or req.doubled:
            return False
        if req.route == "/api/login":
            return True  # a login with a right password needs no session
        if req.session_role < 0 or not req.csrf_ok:
            return False
        name = req.route.rsplit("/", 1)[-1]
        if req.route.startswith("/api/cmd/"):
            needed = int(COMMAND_ROLES.get(name, 1))
        elif req.route == "/api/accounts":
            needed = 2
        else:
            needed = 0
        return req.session_role >= needed


def _state(server: Any, gateway: Any) -> tuple[int, tuple[Any, ...], frozenset[str]]:
    with gateway.lock:
        commands = len(gateway.queries)
    accounts = tuple(
        sorted((a.name, int(a.role), a.password_hash) for a in server.accounts.accounts.values())
    )
    return commands, accounts, frozenset(server.sessions._sessions)


async def fuzz_hmi(n: int, seed: int) -> Tally:
    from hmi.access import RateLimit
    from hmi.accounts import Role
    from testkit.hmi_rig import TEST_ACCOUNTS, password_of, rig

    tally = Tally("HMI requests")
    errors = _Errors()
    watched = [logging.getLogger(name) for name in ("aiohttp", "hmi")]
    for lg in watched:
        lg.addHandler(errors)
    unlimited = RateLimit(rate_per_s=1e6, burst=1_000_000)
    statuses: dict[str, int] = {}
    unauthorised_changes = 0
    no_answer_well_formed = 0
    gateway_timeouts = 0
    commands_sent = 0
    waited = 0
    slow: list[Req] = []
    try:
        async with rig(
            login=None,
            cmd_limit=unlimited,
            login_limit=unlimited,
            login_fail_limit=unlimited,
            push_period_s=0.5,
            min_push_interval_s=0.1,
        ) as r:
            server, gw = r.server, r.gateway
            assert server.port is not None and gw is not None
            port = server.port
            rng = random.Random(seed)
            fz = HmiFuzzer(rng, port, server.settings.lanes)

            async def login(name: str) -> None:
                body = json.dumps({"account": name, "password": password_of(name)}).encode()
                data = (
                    f"POST /api/login HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
                    f"Origin: http://127.0.0.1:{port}\r\nContent-Type: application/json\r\n"
                    f"Content-Length: {len(body)}\r\n\r\n"
                ).encode() + body
                status, raw = await _exchange(port, data)
                if status != 200:
                    raise RuntimeError(f"login of {name}: {raw[:300]!r}")
                answer = json.loads(raw.split(b"\r\n\r\n", 1)[1])
                token = next(
                    t for t, s in server.sessions._sessions.items()
                    if s.account == name and s.csrf == answer["csrf"]
                )  # fmt: skip
                fz.sessions[name] = (token, answer["csrf"], int(Role.parse(answer["role"])))

            async def keep_sessions() -> None:
                """Log in again the accounts whose session a (valid) request ended."""
                live = server.sessions._sessions
                for name in TEST_ACCOUNTS:
                    held = fz.sessions.get(name)
                    if held is None or held[0] not in live:
                        await login(name)

            async def alive() -> bool:
                token = fz.sessions["vera"][0]
                data = (
                    f"GET /api/session HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
                    f"Cookie: hmi_session={token}\r\n\r\n"
                ).encode()
                try:
                    status, _ = await _exchange(port, data)
                except OSError:
                    return False
                return status == 200

            await keep_sessions()
            for i in range(n):
                req = fz.request()
                before = _state(server, gw)
                t0 = time.perf_counter()
                wait_s = READ_TIMEOUT_S if req.well_formed else INCOMPLETE_WAIT_S
                try:
                    status, raw = await _exchange(port, req.data, req.head, wait_s)
                except TimeoutError:
                    status, raw = None, b""
                    if req.well_formed:
                        tally.hangs += 1
                        tally.fail(f"no answer in {READ_TIMEOUT_S} s: {req.data[:120]!r}")
                    else:
                        waited += 1  # the server waits for the rest of what it was promised
                except OSError as exc:
                    tally.crashes += 1
                    tally.fail(f"{type(exc).__name__}: {exc} on {req.data[:120]!r}")
                    status, raw = None, b""
                dt = time.perf_counter() - t0
                tally.timed(dt, req.data[:80])
                if dt > HANG_S:
                    slow.append(req)
                after = _state(server, gw)
                key = str(status) if status is not None else "none"
                statuses[key] = statuses.get(key, 0) + 1
                if status is not None and 400 <= status < 500:
                    tally.rejected += 1
                if status == 504:
                    gateway_timeouts += 1
                    tally.fail(f"504 (no answer of the gateway) to {req.data[:160]!r}")
                elif status is not None and status >= 500:
                    tally.crashes += 1
                    tally.fail(f"{status} to {req.data[:160]!r}: {raw[:200]!r}")
                if b"Traceback" in raw:
                    tally.crashes += 1
                    tally.fail(f"traceback in the answer to {req.data[:120]!r}")
                if status is None and req.well_formed:
                    no_answer_well_formed += 1
                    tally.fail(
                        f"no answer to a well-formed request {req.data[:160]!r}: {raw[:80]!r}"
                    )
                commands_sent += after[0] - before[0]
                if after != before:
                    allowed = fz._authorised(req) and (req.route != "/api/login" or req.login_ok)
                    if not allowed:
                        unauthorised_changes += 1
                        what = [
                            w for w, a, b in zip(("command", "accounts", "sessions"), before, after, strict=True)
                            if a != b
                        ]  # fmt: skip
                        tally.fail(f"state change ({', '.join(what)}) by {req.data[:300]!r}")
                    await keep_sessions()
                if errors.records:
                    tally.crashes += len(errors.records)
                    for rec in errors.records:
                        tally.fail(f"logged: {rec} after {req.data[:160]!r}")
                    errors.records.clear()
                if (i + 1) % PROBE_EVERY == 0 and not await alive():
                    tally.crashes += 1
                    tally.fail(f"server dead after input {i}: {req.data[:160]!r}")
                    break
            if not await alive():
                tally.crashes += 1
                tally.fail("server dead at the end")
            rechecked = 0
            for req in slow:  # once more: on a shared machine a slow input may be the machine's
                t0 = time.perf_counter()
                with contextlib.suppress(TimeoutError, OSError):
                    await _exchange(port, req.data, req.head, READ_TIMEOUT_S)
                rechecked += time.perf_counter() - t0 > HANG_S
                await keep_sessions()
            tally.extra = {
                "statuses": dict(sorted(statuses.items())),
                "commands_forwarded": commands_sent,
                "unauthorised_state_changes": unauthorised_changes,
                "no_answer_to_well_formed": no_answer_well_formed,
                "gateway_timeouts": gateway_timeouts,
                "unanswered_incomplete": waited,
                "hangs_on_recheck": rechecked,
            }
    finally:
        for lg in watched:
            lg.removeHandler(errors)
    return tally


def run(n: int, seed: int) -> Tally:
    quiet = {name: logging.getLogger(name) for name in ("hmi", "aiohttp.access")}
    levels = {name: lg.level for name, lg in quiet.items()}
    for lg in quiet.values():  # every refused request logs a warning: 100,000 of them
        lg.setLevel(logging.ERROR)
    try:
        return asyncio.run(fuzz_hmi(n, seed))
    finally:
        for name, lg in quiet.items():
            lg.setLevel(levels[name])
