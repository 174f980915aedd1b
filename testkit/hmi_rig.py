"""Test harness: an HMI server on a free loopback port, a fake gateway, browser-like clients."""

from __future__ import annotations

import asyncio
import json
import tempfile
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import aiohttp

from hmi.accounts import Account, AccountStore, Role, hash_password
from hmi.server import CSRF_HEADER, HmiServer, HmiSettings
from testkit.fake_gateway import FakeGateway
from testkit.ports import free_port

TEST_ST_DIR = Path(__file__).resolve().parent / "data" / "hmi_st_src"
WAIT_S = 15.0
"""Upper bound of every wait for an event (a failing test fails after this, a passing one never
waits for it)."""


TEST_ACCOUNTS = {"vera": Role.VIEWER, "ana": Role.TECHNICIAN, "ada": Role.ADMIN}
"""The accounts of every rig; the password of each is :func:`password_of`."""
TEST_SCRYPT_N = 2**10
"""A cheap scrypt cost for the tests' own accounts (the stored hash carries it)."""


def password_of(name: str) -> str:
    return f"{name}-password-1"


def write_test_accounts(path: Path) -> Path:
    store = AccountStore(
        path,
        {
            name: Account(name, role, hash_password(password_of(name), n=TEST_SCRYPT_N))
            for name, role in TEST_ACCOUNTS.items()
        },
    )
    store.save()
    return path


@dataclass
class Rig:
    server: HmiServer
    gateway: FakeGateway | None
    http: aiohttp.ClientSession
    csrf: str | None = None

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.server.port}"

    async def login(self, name: str, password: str | None = None) -> tuple[int, dict[str, Any]]:
        """Log the rig's client in as ``name`` (as the page does); keeps the CSRF token."""
        status, answer = await self.raw_post(
            "/api/login", {"account": name, "password": password or password_of(name)}
        )
        if status == 200:
            self.csrf = answer["csrf"]
        return status, answer

    async def raw_post(
        self, path: str, body: Any, headers: dict[str, str] | None = None
    ) -> tuple[int, dict[str, Any]]:
        """POST as this HMI's own page would (JSON, Origin, CSRF token), ``headers`` over that.

        A header given as None is left out.
        """
        data = body if isinstance(body, str | bytes) else json.dumps(body)
        h: dict[str, str | None] = {"Content-Type": "application/json", "Origin": self.base}
        if self.csrf:
            h[CSRF_HEADER] = self.csrf
        h.update(headers or {})
        sent = {k: v for k, v in h.items() if v is not None}
        async with self.http.post(f"{self.base}{path}", data=data, headers=sent) as r:
            return r.status, await r.json(content_type=None)

    async def post(self, name: str, body: Any, **kw: Any) -> tuple[int, dict[str, Any]]:
        return await self.raw_post(f"/api/cmd/{name}", body, kw.pop("headers", None))


async def wait_state(
    ws: aiohttp.ClientWebSocketResponse, pred: Callable[[dict[str, Any]], bool]
) -> dict[str, Any]:
    """Read pushed states until one satisfies ``pred``; fails after WAIT_S."""
    async with asyncio.timeout(WAIT_S):
        while True:
            msg = await ws.receive()
            if msg.type != aiohttp.WSMsgType.TEXT:
                raise AssertionError(f"websocket ended while waiting: {msg.type} {msg.data!r}")
            state = json.loads(msg.data)
            assert state["type"] == "state"
            if pred(state):
                return state


@asynccontextmanager
async def rig(
    with_gateway: bool = True, publish: bool = True, login: str | None = "ana", **settings: Any
) -> AsyncIterator[Rig]:
    """HMI + fake gateway (publishing status every 50 ms) + an HTTP client logged in as ``login``.

    The accounts are :data:`TEST_ACCOUNTS`; ``login`` None leaves the client logged out.
    """
    tmp = tempfile.TemporaryDirectory(prefix="hmi-rig-")
    gw: FakeGateway | None = None
    if with_gateway:
        gw = FakeGateway("unit1")
        await asyncio.to_thread(gw.open)
        endpoint = gw.endpoint
    else:
        endpoint = f"tcp/127.0.0.1:{free_port()}"  # nobody listens there
    opts: dict[str, Any] = {
        "unit": "unit1",
        "lanes": 9,
        "port": 0,
        "zenoh_connect": (endpoint,),
        "st_dir": TEST_ST_DIR,
        "push_period_s": 0.1,
        "min_push_interval_s": 0.02,
        "cmd_timeout_s": 3.0,
        "accounts": write_test_accounts(Path(tmp.name) / "accounts.toml"),
    }
    opts.update(settings)
    server = HmiServer(HmiSettings(**opts))
    await server.start()
    if gw is not None and publish:
        gw.start_publishing(0.05)
    # unsafe: the cookie jar keeps cookies of an IP address host (127.0.0.1)
    http = aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True))
    try:
        r = Rig(server, gw, http)
        if login is not None:
            status, answer = await r.login(login)
            assert status == 200, answer
        yield r
    finally:
        await http.close()
        await server.stop()
        if gw is not None:
            await asyncio.to_thread(gw.close)
        tmp.cleanup()
