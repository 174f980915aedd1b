"""What the HMI request fuzz (``bench/fuzz_hmi.py``) found, each as the request that showed it.

Before the fixes: an ``Origin`` with an unclosed IPv6 bracket, a static file name too long for
the file system, a body nested too deeply for the JSON parser and a body compressed wrongly
were answered 500; a second ``Origin`` (or CSRF token, or session cookie) after a right one was
not looked at; an absolute-form request target (``POST http://evil.example/api/...``) was
judged by its ``Host`` header; every malformed request and every client gone in the middle of a
body left an ERROR with a traceback in the process log.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Awaitable, Callable

import pytest

from hmi.access import host_allow_list, origin_allowed
from hmi.server import CSRF_HEADER
from testkit.hmi_rig import WAIT_S, Rig, rig

PULSE = b'{"payload": {"kind": "pulse_nozzle", "index": 3, "pulse_ms": 40}}'


async def raw(r: Rig, data: bytes) -> tuple[int, bytes]:
    """Write ``data`` on a new connection; the status and the answer (read to its end)."""
    reader, writer = await asyncio.open_connection("127.0.0.1", r.server.port)
    try:
        writer.write(data)
        await writer.drain()
        async with asyncio.timeout(WAIT_S):
            head = await reader.readuntil(b"\r\n\r\n")
            length = next(
                int(line.split(b":", 1)[1])
                for line in head.split(b"\r\n")
                if line.lower().startswith(b"content-length:")
            )
            body = await reader.readexactly(length)
    finally:
        writer.close()
    return int(head.split(b" ")[1]), body


def request(
    r: Rig,
    path: str = "/api/cmd/manual",
    body: bytes = PULSE,
    *,
    method: str = "POST",
    host: str | None = None,
    extra: list[tuple[str, str]] | None = None,
    session: bool = True,
    target: str | None = None,
) -> bytes:
    """A request as the page makes it (Host, Origin, JSON, cookie, CSRF), ``extra`` added."""
    assert r.csrf is not None
    host = host or f"127.0.0.1:{r.server.port}"
    token = next(iter(r.server.sessions._sessions))
    headers = [
        ("Host", host),
        ("Origin", f"http://{host}"),
        ("Content-Type", "application/json"),
    ]
    if session:
        headers += [("Cookie", f"hmi_session={token}"), (CSRF_HEADER, r.csrf)]
    headers += extra or []
    headers.append(("Content-Length", str(len(body))))
    head = f"{method} {target or path} HTTP/1.1\r\n" + "".join(f"{k}: {v}\r\n" for k, v in headers)
    return head.encode() + b"\r\n" + body


def run(scenario: Callable[[Rig], Awaitable[None]]) -> None:
    async def main() -> None:
        async with rig(login="ana") as r:
            await scenario(r)

    asyncio.run(main())


def test_an_origin_with_an_unclosed_ipv6_bracket_is_refused_not_a_500() -> None:
    allowed = host_allow_list("127.0.0.1")
    assert not origin_allowed("http://[::1", "127.0.0.1:8080", allowed)

    async def scenario(r: Rig) -> None:
        status, body = await raw(r, request(r, extra=[]).replace(
            f"Origin: http://127.0.0.1:{r.server.port}".encode(), b"Origin: http://[::1"))  # fmt: skip
        assert status == 403 and b"is not this HMI" in body
        get = f"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1:{r.server.port}\r\nOrigin: http://[::1\r\n\r\n"
        status, _ = await raw(r, get.encode())
        assert status == 403
        assert r.gateway is not None and r.gateway.queries == []

    run(scenario)


def test_a_static_file_name_too_long_is_404() -> None:
    async def scenario(r: Rig) -> None:
        get = f"GET /static/{'a' * 300} HTTP/1.1\r\nHost: 127.0.0.1:{r.server.port}\r\n\r\n"
        status, _ = await raw(r, get.encode())
        assert status == 404

    run(scenario)


@pytest.mark.parametrize(
    "path", ["/api/cmd/manual", "/api/login", "/api/accounts"], ids=["cmd", "login", "accounts"]
)
def test_a_body_nested_too_deeply_is_400(path: str) -> None:
    async def scenario(r: Rig) -> None:
        if path == "/api/accounts":
            await r.login("ada")
        status, body = await raw(r, request(r, path, b"[" * 20_000 + b"]" * 20_000))
        assert status == 400, body
        assert r.gateway is not None and r.gateway.queries == []

    run(scenario)


def test_a_compressed_body_is_refused_and_logs_no_traceback(
    caplog: pytest.LogCaptureFixture,
) -> None:
    async def scenario(r: Rig) -> None:
        data = request(r, extra=[("Content-Encoding", "gzip")], body=b"not gzip at all")
        status, body = await raw(r, data)
        assert status == 415 and b"Content-Encoding" in body
        assert r.gateway is not None and r.gateway.queries == []

    with caplog.at_level(logging.WARNING):
        run(scenario)
    assert [rec for rec in caplog.records if rec.levelno >= logging.ERROR] == []


@pytest.mark.parametrize(
    ("extra", "what"),
    [
        ([("Origin", "http://evil.example")], b"Origin"),
        ([(CSRF_HEADER, "x")], CSRF_HEADER.encode()),
        ([("Content-Type", "text/plain")], b"Content-Type"),
        ([("Cookie", "hmi_session=x")], b"hmi_session"),
    ],
    ids=["origin", "csrf", "content-type", "session-cookie"],
)
def test_a_security_header_given_twice_is_refused(
    extra: list[tuple[str, str]], what: bytes
) -> None:
    async def scenario(r: Rig) -> None:
        status, body = await raw(r, request(r, extra=extra))
        # (aiohttp itself refuses a second Content-Type: "Duplicate 'Content-Type' header")
        assert status == 400 and what in body, body
        assert b"more than once" in body or b"Duplicate" in body, body
        assert r.gateway is not None and r.gateway.queries == []
        status, _ = await raw(r, request(r))  # the same request without the second copy
        assert status == 200 and len(r.gateway.queries) == 1

    run(scenario)


def test_the_session_cookie_twice_in_one_header_is_refused() -> None:
    async def scenario(r: Rig) -> None:
        token = next(iter(r.server.sessions._sessions))
        data = request(r, session=False, extra=[
            ("Cookie", f"hmi_session={token}; hmi_session=x"), (CSRF_HEADER, r.csrf or "")])  # fmt: skip
        status, body = await raw(r, data)
        assert status == 400 and b"more than once" in body
        assert r.gateway is not None and r.gateway.queries == []

    run(scenario)


def test_an_absolute_form_target_is_judged_by_its_own_authority() -> None:
    async def scenario(r: Rig) -> None:
        port = r.server.port
        status, _ = await raw(r, request(r, target="http://[::1/api/cmd/manual"))
        assert status == 400  # aiohttp's own refusal of the URL
        for authority in ("evil.example", f"evil.example:{port}"):
            target = f"http://{authority}/api/cmd/manual"
            status, body = await raw(r, request(r, target=target))
            assert status == 403 and b"allow-list" in body, authority
        assert r.gateway is not None and r.gateway.queries == []
        status, _ = await raw(r, request(r, target=f"http://127.0.0.1:{port}/api/cmd/manual"))
        assert status == 200 and len(r.gateway.queries) == 1

    run(scenario)


def test_a_malformed_request_and_a_client_gone_mid_body_log_no_traceback(
    caplog: pytest.LogCaptureFixture,
) -> None:
    async def scenario(r: Rig) -> None:
        status, _ = await raw(r, f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{r.server.port}\r\n"
                              f"Content-Length: -1\r\n\r\n".encode())  # fmt: skip
        assert status == 400
        # a body promised 100 bytes long, 10 sent, then the connection closed
        data = request(r, body=PULSE[:10]).replace(
            b"Content-Length: 10", b"Content-Length: 100")  # fmt: skip
        _, writer = await asyncio.open_connection("127.0.0.1", r.server.port)
        writer.write(data)
        await writer.drain()
        writer.close()
        async with asyncio.timeout(WAIT_S):  # the server's audit entry of it
            while not any("closed the connection" in e["detail"] for e in r.server.audit.recent):
                await asyncio.sleep(0.01)
        assert r.gateway is not None and r.gateway.queries == []

    with caplog.at_level(logging.WARNING):
        run(scenario)
    bad = [rec for rec in caplog.records if rec.levelno >= logging.ERROR or rec.exc_info]
    assert bad == []
    assert any("refused a malformed request" in rec.getMessage() for rec in caplog.records)


def test_a_percent_encoded_command_name_needs_the_same_role_and_token() -> None:
    """``/api/cmd/%6d%6f%64%65`` is ``/api/cmd/mode`` (RFC 3986 2.3): the fuzz's oracle took it
    for another path once; the rules apply to it as to the plain name."""

    async def scenario(r: Rig) -> None:
        mode = b'{"payload": {"mode": "manual"}}'
        path = "/api/cmd/%6d%6f%64%65"
        status, _ = await raw(r, request(r, path, mode, session=False))
        assert status == 401
        no_token = request(r, path, mode).replace(f"{CSRF_HEADER}: {r.csrf}".encode(), b"X-N: 1")
        status, _ = await raw(r, no_token)
        assert status == 403
        assert r.gateway is not None and r.gateway.queries == []
        await r.login("vera")  # a viewer
        status, _ = await raw(r, request(r, path, mode))
        assert status == 403 and r.gateway.queries == []
        await r.login("ana")  # a technician, with the token
        status, _ = await raw(r, request(r, path, mode))
        assert status == 200 and [q[0] for q in r.gateway.queries] == ["mode"]

    run(scenario)
