"""The HMI web server: one static page, a WebSocket that pushes the unit's state, a command API.

Routes (all on one port, bound to 127.0.0.1 unless told otherwise), with the role each needs
(:mod:`hmi.accounts`; "-" needs no session):

- ``GET /``, ``GET /static/<file>``  -          the page and its CSS/JS (no unit data in them)
- ``POST /api/login``                -          ``{"account", "password"}``: a session cookie
                                                (HttpOnly, SameSite=Strict) and its CSRF token
- ``GET /api/session``               viewer     who is logged in, the CSRF token
- ``POST /api/logout``               viewer
- ``GET /ws``                        viewer     WebSocket: the server pushes ``{"type": "state",
                                                ...}`` (see :meth:`hmi.state.UnitView.snapshot`)
                                                on every change, at most every
                                                ``min_push_interval_s``, at least every
                                                ``push_period_s``
- ``GET /api/state``                 viewer     the same snapshot once, as JSON
- ``POST /api/cmd/<name>``           by name    ``{"payload": {...}}``: one command of the
                                                gateway's queryable (:data:`COMMAND_ROLES`;
                                                payloads as in :data:`gateway.messages.COMMANDS`),
                                                validated here with the gateway's models, rate
                                                limited, recorded with the session's account,
                                                sent to ``weeder/<unit>/cmd/<name>``, and answered
                                                with the gateway's reply and the HMI's reading
- ``GET /api/audit``                 technician the last entries of the audit log
- ``GET /api/accounts``, ``POST /api/accounts``  admin  list, add, change, delete accounts

Every request must carry a ``Host`` of the allow-list (loopback, the bind address,
``allowed_hosts``): a DNS-rebinding page, whose requests carry its own name, is refused. Every
state-changing request (any method but GET/HEAD) must carry an ``Origin`` of the allow-list equal
to its ``Host``, an ``application/json`` body and, once logged in, the session's CSRF token in
``X-CSRF-Token``. Every request but the page's own files, and every refusal, goes to the audit log.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from aiohttp import WSMsgType, web
from aiohttp.http_exceptions import HttpProcessingError
from pydantic import BaseModel, ValidationError

from gateway.messages import COMMANDS, ManualCommand
from hmi.access import (
    AuditLog,
    RateLimit,
    RateLimiter,
    Session,
    SessionStore,
    csrf_ok,
    host_allow_list,
    host_allowed,
    origin_allowed,
    take_all,
)
from hmi.accounts import (
    PASSWORD_MAX_CHARS,
    AccountsError,
    AccountStore,
    Role,
    burn_time,
    verify_password,
)
from hmi.bridge import CommandReply, ZenohBridge
from hmi.names import load_enum_members
from hmi.state import RequestRecord, UnitView, utc_now_iso

logger = logging.getLogger(__name__)

STATIC_DIR = Path(__file__).resolve().parent / "static"
PAGE_COMMANDS = tuple(name for name in COMMANDS if name != "status")
"""Commands the page may send (``status`` is the gateway's own read-back, not an action)."""
RANKS = 3
"""Ranks a manual ``run_rank`` may name: 0 front stamp, 1 rear stamp, 2 sprayers."""
COMMAND_ROLES: dict[str, Role] = {
    "manual": Role.TECHNICIAN,
    "mode": Role.TECHNICIAN,
    "ack_fault": Role.ADMIN,
    "lead_times": Role.ADMIN,
}
"""The lowest role that may send each command (an unknown name needs a technician, then is 400)."""
COOKIE = "hmi_session"
CSRF_HEADER = "X-CSRF-Token"
MAX_BODY_BYTES = 64 * 1024
SAFE_METHODS = frozenset({"GET", "HEAD"})
SINGLE_HEADERS = ("Host", "Origin", "Content-Type", CSRF_HEADER)
"""Headers the access rules read: a request giving one of them twice is refused (400), as is
one naming the session cookie twice (which copy a check reads would otherwise decide)."""
SESSION = web.RequestKey("session", Session | None)  # type: ignore[arg-type]
"""The request's session (from its cookie), None without one."""
AUDIT = web.RequestKey("audit", dict)
"""What a handler adds to the request's audit entry (result, detail, payload)."""
SECURITY_HEADERS = {
    "X-Content-Type-Options": "nosniff",
    "X-Frame-Options": "DENY",
    "Referrer-Policy": "no-referrer",
    "Content-Security-Policy": (
        "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self'; "
        "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'self'"
    ),
}


@dataclass(frozen=True)
class HmiSettings:
    """How one HMI process runs.

    Parameters
    ----------
    unit:
        Unit name (Zenoh key prefix ``weeder/<unit>/``).
    lanes:
        Tool lanes per rank, from the unit configuration (``unit.lanes``).
    host, port:
        Where the web server listens. Defaults to 127.0.0.1:8080; port 0 picks a free port.
    zenoh_connect, zenoh_listen:
        Zenoh locators of this peer.
    stale_after_s:
        A status older than this shows "no gateway". Defaults to 2.0 s.
    cmd_timeout_s:
        How long a command waits for the gateway's reply. Defaults to 5.0 s.
    push_period_s, min_push_interval_s:
        The page gets a state at least every ``push_period_s`` and at most every
        ``min_push_interval_s``. Default to 0.5 s and 0.1 s.
    request_log:
        JSON-lines file every command is appended to (besides the process log). None: log only.
    st_dir:
        PLC sources to read ``E_Fault``/``E_ManualResult`` names from. None: the repository's.
    accounts:
        The accounts file (:mod:`hmi.accounts`). Required: the server does not start without.
    audit_log:
        JSON-lines file of every request and refusal (:class:`hmi.access.AuditLog`). None: kept
        in memory (``/api/audit``) and in the process log only.
    allowed_hosts:
        Host names (or addresses) the unit is reached by, besides 127.0.0.1, localhost, ::1 and
        the bind address. A ``Host`` or ``Origin`` naming anything else is refused.
    cmd_limit:
        Commands (``/api/cmd/*``) per account and, separately, per client address. Defaults to a
        burst of 10, then 2 per second; excess answered 429 and not sent.
    login_limit:
        Login attempts per client address. Defaults to a burst of 5, then one per 5 s.
    login_fail_limit:
        Failed logins per account name. Defaults to a burst of 5, then one per minute.
    session_idle_s, session_max_s:
        A session ends after this long unused, and this long after login. Default 30 min, 12 h.
    cookie_secure:
        Mark the session cookie ``Secure`` (when a TLS proxy serves the page). Defaults to False.
    """

    unit: str
    lanes: int
    host: str = "127.0.0.1"
    port: int = 8080
    zenoh_connect: tuple[str, ...] = ()
    zenoh_listen: tuple[str, ...] = ()
    stale_after_s: float = 2.0
    cmd_timeout_s: float = 5.0
    push_period_s: float = 0.5
    min_push_interval_s: float = 0.1
    request_log: Path | None = None
    st_dir: Path | None = None
    accounts: Path | None = None
    audit_log: Path | None = None
    allowed_hosts: tuple[str, ...] = ()
    cmd_limit: RateLimit = RateLimit(rate_per_s=2.0, burst=10)
    login_limit: RateLimit = RateLimit(rate_per_s=0.2, burst=5)
    login_fail_limit: RateLimit = RateLimit(rate_per_s=1 / 60, burst=5)
    session_idle_s: float = 1800.0
    session_max_s: float = 12 * 3600.0
    cookie_secure: bool = False

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ValueError(f"port={self.port}: expected 0..65535")
        for name in (
            "stale_after_s",
            "cmd_timeout_s",
            "push_period_s",
            "min_push_interval_s",
            "session_idle_s",
            "session_max_s",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name}={getattr(self, name)}: expected > 0")


class _ClientErrorLog(logging.Filter):
    """aiohttp logs every request it cannot parse (a 400 it answers itself) as an error with a
    traceback; on a network anyone can fill the log so. This turns those into one warning line;
    errors of the server itself are left as they are."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if isinstance(exc, web.RequestPayloadError):  # a body it could not decode or frame
            exc = exc.__cause__
        if isinstance(exc, HttpProcessingError) and 400 <= exc.code < 500:
            record.msg = "refused a malformed request%s: %s"
            record.args = (f" from {record.args[0]}" if record.args else "", exc.message)
            record.levelno, record.levelname = logging.WARNING, "WARNING"
            record.exc_info = record.exc_text = None
        return True


CLIENT_ERROR_LOG = _ClientErrorLog()


class BodyError(Exception):
    """A request body that is not one JSON value (the text says why)."""


async def _json_body(request: web.Request) -> Any:
    """The request's JSON body, or a :class:`BodyError` (returned, not raised) saying why not:
    not UTF-8, not JSON, nested too deeply for the parser, or cut off by the client."""
    try:
        return await request.json()
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        return BodyError(f"not JSON ({exc})")
    except RecursionError:
        return BodyError("not JSON (nested too deeply)")
    except ConnectionError:
        return BodyError("the client closed the connection before the end of the body")
    except web.RequestPayloadError as exc:  # broken chunks, a compressed body that is not
        return BodyError(f"unreadable ({exc.__cause__ or exc})")


class _BadRequest(Exception):
    """A command the HMI does not send; the text says which key and what was expected."""


def _manual_index_error(cmd: ManualCommand, lanes: int) -> str | None:
    limit = {"pulse_cylinder": 2 * lanes, "pulse_nozzle": lanes, "run_rank": RANKS}[cmd.kind]
    if cmd.index >= limit:
        return f"payload.index: {cmd.index} is out of range for {cmd.kind}, expected 0..{limit - 1}"
    return None


ACCEPTING_RESULTS = frozenset({"OK", "DONE", "STARTED", "RUNNING", "EXECUTING"})
"""Endings of ``E_ManualResult`` names (besides any ``...ACCEPTED...``) that mean the PLC took the
request, whatever prefix the enumeration uses (``MrAccepted``, ``MANUAL_OK``, ``Started``)."""


def _manual_accepted(name: str) -> bool:
    upper = name.upper().replace("_", "")
    if "NOT" in upper or "REFUS" in upper or "REJECT" in upper:
        return False
    return "ACCEPT" in upper or upper.endswith(tuple(ACCEPTING_RESULTS))


def read_reply(
    command: str,
    reply: dict[str, Any],
    manual_names: dict[int, str],
    manual_texts: dict[int, str] | None = None,
) -> tuple[str, str]:
    """``(outcome, reason)`` of a gateway reply.

    ``ok`` false is "refused" (the reason is the gateway's ``error``). For ``manual`` the gateway's
    ``ok`` only says the PLC answered: the outcome is the PLC's ``result`` (an ``E_ManualResult``
    value), "accepted" or "refused" by its name, or "answered" when the names are unknown.
    """
    texts = [v for k in ("reason", "error", "detail") if isinstance(v := reply.get(k), str) and v]
    if reply.get("ok") is not True:
        return "refused", "; ".join(texts) or "the gateway refused without a reason"
    code = reply.get("result")
    if command != "manual" or not isinstance(code, int) or isinstance(code, bool):
        return "accepted", "; ".join(texts)
    name = manual_names.get(code)
    rid = reply.get("request_id")
    where = f" (request id {rid})" if isinstance(rid, int) else ""
    if name is None:
        return "answered", f"PLC result {code}{where}: E_ManualResult names not found"
    outcome = "accepted" if _manual_accepted(name) else "refused"
    text = (manual_texts or {}).get(code, "")
    head = f"PLC result {code} {name}" + (f": {text}" if text else "") + where
    return outcome, "; ".join([head, *texts])


class HmiServer:
    """The web server and its Zenoh bridge for one unit; ``await start()``, ``await stop()``."""

    def __init__(self, settings: HmiSettings, view: UnitView | None = None) -> None:
        self.settings = settings
        if view is None:
            faults = load_enum_members("E_Fault", settings.st_dir)
            results = load_enum_members("E_ManualResult", settings.st_dir)
            view = UnitView(
                settings.unit,
                settings.lanes,
                stale_after_s=settings.stale_after_s,
                fault_names={v: m.name for v, m in faults.items()},
                manual_names={v: m.name for v, m in results.items()},
                fault_texts={v: m.text for v, m in faults.items()},
                manual_texts={v: m.text for v, m in results.items()},
            )
        self.view = view
        self.bridge = ZenohBridge(
            settings.unit,
            settings.zenoh_connect,
            settings.zenoh_listen,
            on_status=self._on_status,
            on_fate=self._on_fate,
        )
        if settings.accounts is None:
            raise AccountsError(
                "accounts: no accounts file given; create the first admin with "
                "python -m hmi adduser --accounts FILE --role admin NAME"
            )
        self.accounts = AccountStore.load(settings.accounts)
        self.allowed_hosts = host_allow_list(settings.host, settings.allowed_hosts)
        self.sessions = SessionStore(settings.session_idle_s, settings.session_max_s)
        self.audit = AuditLog(settings.audit_log)
        self._cmd_by_account = RateLimiter(settings.cmd_limit)
        self._cmd_by_client = RateLimiter(settings.cmd_limit)
        self._login_by_client = RateLimiter(settings.login_limit)
        self._login_fail_by_name = RateLimiter(settings.login_fail_limit)
        self._clock = time.monotonic
        server_log = logging.getLogger("aiohttp.server")
        if CLIENT_ERROR_LOG not in server_log.filters:
            server_log.addFilter(CLIENT_ERROR_LOG)
        self.app = web.Application(middlewares=[self._guard], client_max_size=MAX_BODY_BYTES)
        self.app.on_response_prepare.append(self._security_headers)
        self.app.add_routes(
            [
                web.get("/", self._page),
                web.post("/api/login", self._login),
                web.post("/api/logout", self._logout),
                web.get("/api/session", self._session),
                web.get("/ws", self._websocket),
                web.get("/api/state", self._state),
                web.get("/api/audit", self._audit),
                web.get("/api/accounts", self._accounts_list),
                web.post("/api/accounts", self._accounts_change),
                web.post("/api/cmd/{name}", self._command),
                web.static("/static", STATIC_DIR),
            ]
        )
        self._changed = asyncio.Event()
        self._clients: dict[web.WebSocketResponse, asyncio.Event] = {}
        self._latest = json.dumps(self.view.snapshot())
        self._runner: web.AppRunner | None = None
        self._pusher: asyncio.Task[None] | None = None
        self._prober: asyncio.Task[None] | None = None
        self._stopping = False
        self.port: int | None = None
        """The port actually bound (after :meth:`start`)."""

    # --- lifetime ----------------------------------------------------------------------------

    async def start(self) -> int:
        await self.bridge.start()
        self._runner = web.AppRunner(
            self.app, handle_signals=False, access_log=None, shutdown_timeout=2.0
        )
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.settings.host, self.settings.port)
        await site.start()
        server = site._server  # the asyncio server: the only place the bound port is known
        assert server is not None and server.sockets
        self.port = server.sockets[0].getsockname()[1]
        self._pusher = asyncio.create_task(self._push_loop(), name="hmi-push")
        self._prober = asyncio.create_task(self._probe_loop(), name="hmi-probe")
        logger.info(
            "HMI of unit %s on http://%s:%d/", self.settings.unit, self.settings.host, self.port
        )
        logger.info(
            "%d accounts from %s; Host allow-list %s",
            len(self.accounts.accounts),
            self.settings.accounts,
            ", ".join(sorted(self.allowed_hosts)),
        )
        return self.port

    async def stop(self) -> None:
        self._stopping = True
        self._changed.set()
        for task in (self._pusher, self._prober):
            if task is not None:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task
        self._pusher = self._prober = None
        for ws in list(self._clients):
            await ws.close(message=b"HMI stopping")
        if self._runner is not None:
            await self._runner.cleanup()
            self._runner = None
        await self.bridge.close()
        logger.info("HMI of unit %s stopped", self.settings.unit)

    # --- state push ----------------------------------------------------------------------------

    def _on_status(self, data: bytes) -> None:
        self.view.on_status(data)
        self._changed.set()

    def _on_fate(self, data: bytes) -> None:
        self.view.on_fate(data)
        self._changed.set()

    def _publish(self) -> None:
        self._latest = json.dumps(self.view.snapshot())
        for event in self._clients.values():
            event.set()

    async def _push_loop(self) -> None:
        s = self.settings
        loop = asyncio.get_running_loop()
        last_push = -float("inf")
        while not self._stopping:
            # asyncio.timeout, not wait_for: Python 3.11's wait_for can swallow a cancellation
            # that races with the event being set, and stop() would then wait for ever
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(s.push_period_s):
                    await self._changed.wait()
            hold_s = last_push + s.min_push_interval_s - loop.time()
            if hold_s > 0:
                await asyncio.sleep(hold_s)  # rate limit of a burst, not synchronisation
            self._changed.clear()
            self._publish()
            last_push = loop.time()

    async def _probe_loop(self) -> None:
        """Ask the gateway for its status when its publications stop.

        The gateway publishes status only while it has the PLC; without the PLC it still
        answers ``cmd/status`` (with ``connected`` false). Asking once the last status is half
        ``stale_after_s`` old tells "gateway there, PLC unreachable" from "no gateway". While
        statuses flow nothing is asked.
        """
        s = self.settings
        period_s = s.stale_after_s / 4
        while not self._stopping:
            await asyncio.sleep(period_s)
            state, age_s = self.view.gateway_state()
            if state == "live" and age_s is not None and age_s < s.stale_after_s / 2:
                continue
            answer = await self.bridge.command("status", None, min(s.cmd_timeout_s, period_s))
            reply = answer.reply
            if reply is None:
                continue  # nobody answered: the age keeps growing
            if reply.get("ok") is True and isinstance(reply.get("status"), dict):
                self._on_status(json.dumps(reply["status"]).encode())
            else:
                self.view.reject_status(f"cmd/status reply without a status: {str(reply)[:200]}")
                self._changed.set()

    async def _send_loop(self, ws: web.WebSocketResponse, event: asyncio.Event, token: str) -> None:
        """Send the newest state whenever there is one; a slow browser just skips states.

        The socket is closed once its session has ended (logout, account changed, expired).
        """
        while not ws.closed:
            await event.wait()
            event.clear()
            if self.sessions.get(token, self._clock()) is None:
                await ws.close(code=4401, message=b"session ended")
                return
            await ws.send_str(self._latest)

    # --- routes --------------------------------------------------------------------------------

    def _required_role(self, request: web.Request) -> Role | None:
        """The lowest role a route needs; None for the page, its files and the login."""
        path = request.path
        if path == "/" or path.startswith("/static/") or path == "/api/login":
            return None
        if request.match_info.http_exception is not None:
            return None  # no such route: its 404 (or 405) says no more than that
        if path.startswith("/api/cmd/"):
            return COMMAND_ROLES.get(request.match_info.get("name", ""), Role.TECHNICIAN)
        if path == "/api/audit":
            return Role.TECHNICIAN
        if path == "/api/accounts":
            return Role.ADMIN
        return Role.VIEWER

    def _refusal(self, request: web.Request) -> tuple[int, str] | None:
        """``(HTTP status, reason)`` when the request may not reach its handler."""
        for name in SINGLE_HEADERS:
            if len(request.headers.getall(name, ())) > 1:
                return 400, f"header {name} given more than once"
        cookies = [
            c.split("=", 1)[0].strip()
            for line in request.headers.getall("Cookie", ())
            for c in line.split(";")
        ]
        if cookies.count(COOKIE) > 1:
            return 400, f"cookie {COOKIE} given more than once"
        host = request.headers.get("Host")
        if request.raw_path.startswith(("http://", "https://")):
            # absolute form, "POST http://name/api/..." (RFC 9112 3.2.2): it names the host
            try:
                host = urlsplit(request.raw_path).netloc
            except ValueError:  # "http://[::1/...": an unclosed IPv6 bracket
                host = None
        if not host_allowed(host, self.allowed_hosts):
            return 403, f"Host {host!r} is not in the allow-list (DNS rebinding?)"
        origin = request.headers.get("Origin")
        if request.method not in SAFE_METHODS:
            if origin is None:
                return 403, "a state-changing request without Origin"
            if not origin_allowed(origin, host, self.allowed_hosts):
                return 403, f"Origin {origin!r} is not this HMI"
            if request.content_type != "application/json":
                return 415, f"Content-Type {request.content_type!r}: expected application/json"
            encoding = request.headers.get("Content-Encoding")
            if encoding is not None and encoding.strip().lower() != "identity":
                return 415, f"Content-Encoding {encoding!r}: expected none"
        elif origin is not None and not origin_allowed(origin, host, self.allowed_hosts):
            return 403, f"Origin {origin!r} is not this HMI"  # a cross-site WebSocket or fetch
        needed = self._required_role(request)
        if needed is None:
            return None
        session: Session | None = request[SESSION]
        if session is None:
            return 401, "not logged in"
        if session.role < needed:
            return (
                403,
                f"account {session.account} ({session.role.label}) may not: needs {needed.label}",
            )
        if request.method not in SAFE_METHODS and not csrf_ok(
            session, request.headers.get(CSRF_HEADER)
        ):
            return 403, f"missing or wrong {CSRF_HEADER}"
        return None

    @web.middleware
    async def _guard(self, request: web.Request, handler: Any) -> web.StreamResponse:
        request[SESSION] = self.sessions.get(request.cookies.get(COOKIE), self._clock())
        request[AUDIT] = {}
        refusal = self._refusal(request)
        if refusal is not None:
            status, reason = refusal
            logger.warning(
                "refused %s %s from %s (%s): %s",
                request.method,
                request.path,
                request.remote,
                request[SESSION].account if request[SESSION] else "no session",
                reason,
            )
            request[AUDIT].update(result="refused", detail=reason)
            response: web.StreamResponse = web.json_response(
                {"outcome": "refused", "error": reason}, status=status
            )
        else:
            try:
                response = await handler(request)
            except web.HTTPException as exc:  # a 404 of the static files, a 405
                self._audit_request(request, exc.status)
                raise
            except OSError:  # a static file name the file system refuses (too long)
                if not request.path.startswith("/static/"):
                    raise
                self._audit_request(request, 404)
                raise web.HTTPNotFound() from None
        self._audit_request(request, response.status)
        return response

    def _audit_request(self, request: web.Request, status: int) -> None:
        path = request.path
        if (
            status < 400
            and request.method in SAFE_METHODS
            and (path == "/" or path.startswith("/static/"))
        ):
            return  # the page's own files: not an action
        session: Session | None = request[SESSION]
        extra = request[AUDIT]
        entry = {
            "t_utc": utc_now_iso(),
            "account": session.account if session else None,
            "role": session.role.label if session else None,
            "client": request.remote or "?",
            "action": f"{request.method} {path}",
            "result": extra.pop("result", "ok" if status < 400 else "refused"),
            "status": status,
            "detail": extra.pop("detail", ""),
            **extra,
        }
        self.audit.write(entry)

    async def _security_headers(self, request: web.Request, response: web.StreamResponse) -> None:
        for k, v in SECURITY_HEADERS.items():
            response.headers.setdefault(k, v)
        if request.path.startswith("/api/"):
            response.headers["Cache-Control"] = "no-store"

    # --- accounts and sessions ---------------------------------------------------------------

    async def _login(self, request: web.Request) -> web.Response:
        client = request.remote or "?"
        now = self._clock()
        wait = self._login_by_client.retry_after_s(client, now)
        if wait > 0:
            return self._rate_limited(request, wait, "login attempts from this client")
        self._login_by_client.take(client, now)
        body = await _json_body(request)
        if (
            not isinstance(body, dict)
            or set(body) != {"account", "password"}
            or not isinstance(body["account"], str)
            or not isinstance(body["password"], str)
            or not 0 < len(body["account"]) <= 64
            or len(body["password"]) > PASSWORD_MAX_CHARS
        ):
            request[AUDIT].update(result="invalid", detail="login body")
            return web.json_response(
                {"outcome": "invalid", "error": 'body: expected {"account": ..., "password": ...}'},
                status=400,
            )
        name, password = body["account"], body["password"]
        wait = self._login_fail_by_name.retry_after_s(name, now)
        if wait > 0:
            return self._rate_limited(request, wait, "failed logins of this account")
        account = self.accounts.get(name)
        if account is None:
            await asyncio.to_thread(burn_time, password)
            ok = False
        else:
            ok = await asyncio.to_thread(verify_password, password, account.password_hash)
        if not ok:
            self._login_fail_by_name.take(name, self._clock())
            logger.warning("login refused from %s: wrong account or password", client)
            request[AUDIT].update(result="failed", detail="wrong account or password")
            return web.json_response(
                {"outcome": "refused", "error": "wrong account or password"}, status=401
            )
        old = request[SESSION]
        if old is not None:
            self.sessions.drop(old.token)
        session = self.sessions.create(account.name, account.role, client, self._clock())
        request[SESSION] = session
        logger.info("login of %s (%s) from %s", account.name, account.role.label, client)
        response = web.json_response(self._session_view(session))
        response.set_cookie(
            COOKIE,
            session.token,
            httponly=True,
            samesite="Strict",
            secure=self.settings.cookie_secure,
            path="/",
        )
        return response

    def _session_view(self, session: Session) -> dict[str, Any]:
        return {
            "account": session.account,
            "role": session.role.label,
            "csrf": session.csrf,
            "may": sorted(c for c, r in COMMAND_ROLES.items() if session.role >= r),
        }

    async def _logout(self, request: web.Request) -> web.Response:
        session: Session = request[SESSION]
        self.sessions.drop(session.token)
        response = web.json_response({"outcome": "logged out"})
        response.del_cookie(COOKIE, path="/")
        return response

    async def _session(self, request: web.Request) -> web.Response:
        return web.json_response(self._session_view(request[SESSION]))

    async def _audit(self, request: web.Request) -> web.Response:
        return web.json_response({"entries": list(self.audit.recent)[:200]})

    async def _accounts_list(self, request: web.Request) -> web.Response:
        return web.json_response(
            {
                "accounts": [
                    {"account": a.name, "role": a.role.label}
                    for a in sorted(self.accounts.accounts.values(), key=lambda a: a.name)
                ]
            }
        )

    async def _accounts_change(self, request: web.Request) -> web.Response:
        """``{"account", "role", "password"?}`` adds or changes; ``{"account", "delete": true}``."""
        body = await _json_body(request)
        try:
            if not isinstance(body, dict) or not isinstance(body.get("account"), str):
                raise AccountsError('body: expected {"account", "role", "password"} or "delete"')
            name = body["account"]
            if body.get("delete") is True and set(body) == {"account", "delete"}:
                self.accounts.delete(name)
                what = "deleted"
            elif set(body) <= {"account", "role", "password"} and isinstance(body.get("role"), str):
                password = body.get("password")
                if password is not None and not isinstance(password, str):
                    raise AccountsError("password: expected a string")
                role = Role.parse(body["role"])
                await asyncio.to_thread(self.accounts.set, name, role, password)
                what = f"set to {role.label}" + (" with a new password" if password else "")
            else:
                raise AccountsError('body: expected {"account", "role", "password"} or "delete"')
        except ValueError as exc:
            request[AUDIT].update(result="invalid", detail=str(exc))
            return web.json_response({"outcome": "invalid", "error": str(exc)}, status=400)
        dropped = self.sessions.drop_account(name)
        detail = f"account {name} {what}; {dropped} sessions ended"
        logger.info("%s by %s", detail, request[SESSION].account)
        request[AUDIT].update(detail=detail)
        return await self._accounts_list(request)

    def _rate_limited(self, request: web.Request, wait_s: float, what: str) -> web.Response:
        reason = f"too many {what}: retry in {wait_s:.1f} s"
        logger.warning(
            "rate limit: %s %s from %s: %s", request.method, request.path, request.remote, reason
        )
        request[AUDIT].update(result="rate-limited", detail=reason)
        return web.json_response(
            {"outcome": "rate-limited", "reason": reason},
            status=429,
            headers={"Retry-After": str(max(1, round(wait_s + 0.5)))},
        )

    async def _page(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-cache"})

    async def _state(self, request: web.Request) -> web.Response:
        return web.json_response(self.view.snapshot())

    async def _websocket(self, request: web.Request) -> web.StreamResponse:
        if self._stopping:
            return web.json_response({"error": "HMI stopping"}, status=503)
        ws = web.WebSocketResponse(heartbeat=10.0)
        await ws.prepare(request)
        event = asyncio.Event()
        self._clients[ws] = event
        logger.info("browser %s connected (%d open)", request.remote, len(self._clients))
        await ws.send_str(json.dumps(self.view.snapshot()))
        session: Session = request[SESSION]
        request[AUDIT]["detail"] = "websocket closed"
        sender = asyncio.create_task(self._send_loop(ws, event, session.token), name="hmi-ws-send")
        try:
            async for msg in ws:
                if msg.type != WSMsgType.TEXT:
                    continue
                try:
                    data = json.loads(msg.data)
                except json.JSONDecodeError as exc:
                    self.view.reject_browser(f"{request.remote}: not JSON: {exc}")
                    continue
                if not (isinstance(data, dict) and data.get("type") == "ping"):
                    self.view.reject_browser(
                        f"{request.remote}: unknown message, expected {{'type': 'ping'}}"
                    )
        finally:
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, ConnectionError):
                await sender
            self._clients.pop(ws, None)
            logger.info("browser %s disconnected (%d open)", request.remote, len(self._clients))
        return ws

    def _parse_command(self, name: str, body: Any) -> BaseModel | None:
        if name not in PAGE_COMMANDS:
            raise _BadRequest(f"command {name!r}: expected one of {', '.join(PAGE_COMMANDS)}")
        if not isinstance(body, dict):
            raise _BadRequest("body: expected a JSON object {payload}")
        unknown = set(body) - {"payload"}
        if unknown:
            raise _BadRequest(
                f"body: unknown keys {sorted(unknown)}, expected payload "
                "(who sends it is the session's account)"
            )
        model = COMMANDS[name]
        payload = body.get("payload")
        if model is None:
            if payload not in (None, {}):
                raise _BadRequest(f"payload: command {name!r} takes no payload")
            return None
        try:
            cmd = model.model_validate(payload)
        except ValidationError as exc:
            detail = "; ".join(
                f"payload.{'.'.join(str(p) for p in e['loc']) or '<payload>'}: {e['msg']}"
                for e in exc.errors(include_url=False)
            )
            raise _BadRequest(detail) from None
        if isinstance(cmd, ManualCommand):
            error = _manual_index_error(cmd, self.settings.lanes)
            if error:
                raise _BadRequest(error)
        return cmd

    async def _command(self, request: web.Request) -> web.Response:
        name = request.match_info["name"]
        remote = request.remote or "?"
        session: Session = request[SESSION]
        account = session.account
        wait = take_all(
            [(self._cmd_by_account, account), (self._cmd_by_client, remote)], self._clock()
        )
        if wait > 0:
            return self._rate_limited(request, wait, "commands")
        body = await _json_body(request)
        try:
            if isinstance(body, BodyError):
                raise _BadRequest(f"body: {body}")
            cmd = self._parse_command(name, body)
        except _BadRequest as exc:
            reason = f"cmd/{name} by {account} from {remote}: {exc}"
            self.view.reject_command(reason)
            self._changed.set()
            request[AUDIT].update(result="invalid", detail=str(exc))
            return web.json_response({"outcome": "invalid", "reason": str(exc)}, status=400)

        payload = cmd.model_dump(mode="json") if cmd is not None else {}
        logger.info("cmd/%s %s by %s from %s: sending", name, payload, account, remote)
        t0 = time.monotonic()
        answer: CommandReply = await self.bridge.command(
            name,
            cmd.model_dump_json().encode() if cmd is not None else None,
            self.settings.cmd_timeout_s,
        )
        latency_ms = round((time.monotonic() - t0) * 1000.0, 2)
        if answer.reply is None:
            outcome, reason = "no answer", answer.error
        else:
            outcome, reason = read_reply(
                name, answer.reply, self.view.manual_names, self.view.manual_texts
            )
        record = RequestRecord(
            t_utc=utc_now_iso(),
            account=account,
            remote=remote,
            command=name,
            payload=payload,
            outcome=outcome,
            reason=reason,
            latency_ms=latency_ms,
            reply=answer.reply,
        )
        logger.info(
            "cmd/%s %s by %s from %s: %s%s (%.1f ms)",
            name,
            payload,
            account,
            remote,
            outcome,
            f" ({reason})" if reason else "",
            latency_ms,
        )
        request[AUDIT].update(result=outcome, detail=reason, payload=payload)
        self._append_request_log(record)
        self.view.record_request(record)
        self._changed.set()
        status = 504 if outcome == "no answer" else 200
        return web.json_response(asdict(record), status=status)

    def _append_request_log(self, record: RequestRecord) -> None:
        path = self.settings.request_log
        if path is None:
            return
        try:
            with path.open("a", encoding="utf-8") as fh:
                fh.write(json.dumps(asdict(record)) + "\n")
        except OSError as exc:
            logger.error("cannot append to the request log %s: %s", path, exc.strerror)
