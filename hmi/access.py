"""Who may reach the HMI and do what: sessions, rate limits, the Host/Origin rules, the audit log.

Nothing here knows aiohttp; :mod:`hmi.server` applies it to each request. Every clock is a
monotonic one passed in (``now_s``), so the rules are tested without waiting.
"""

from __future__ import annotations

import hmac
import json
import logging
import secrets
from collections import OrderedDict, deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from hmi.accounts import Role

logger = logging.getLogger(__name__)

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
"""Always in the Host allow-list: a browser on the machine itself."""
WILDCARD_HOSTS = ("0.0.0.0", "::", "")


def host_allow_list(bind_host: str, extra: tuple[str, ...] = ()) -> frozenset[str]:
    """The host names a request's ``Host`` may carry: loopback, the bind address, ``extra``.

    A wildcard bind (``0.0.0.0``) adds nothing: the names the unit is reached by must then be
    listed (``allowed_hosts``), or only loopback passes.
    """
    names = {*LOOPBACK_HOSTS, *(h.lower() for h in extra)}
    if bind_host not in WILDCARD_HOSTS:
        names.add(bind_host.lower())
    return frozenset(names)


def split_host(host: str) -> tuple[str, str]:
    """``("example", "8080")`` of a Host header (``[::1]:80`` too); port "" when absent."""
    host = host.strip().lower()
    if host.startswith("["):
        name, _, rest = host[1:].partition("]")
        return name, rest[1:] if rest.startswith(":") else ""
    if host.count(":") == 1:
        name, _, port = host.partition(":")
        return name, port
    return host, ""


def host_allowed(host: str | None, allowed: frozenset[str]) -> bool:
    if not host:
        return False
    name, port = split_host(host)
    return name in allowed and (port == "" or port.isdigit())


def origin_allowed(origin: str | None, host: str | None, allowed: frozenset[str]) -> bool:
    """An ``Origin`` of this HMI: http(s), a host of the allow-list, the port of ``Host``."""
    if not origin or not host or origin == "null":
        return False
    try:
        parts = urlsplit(origin)
    except ValueError:  # "http://[::1": an unclosed IPv6 bracket
        return False
    if parts.scheme not in ("http", "https") or parts.path not in ("", "/"):
        return False
    try:
        port = parts.port
    except ValueError:
        return False
    default = 443 if parts.scheme == "https" else 80
    name = (parts.hostname or "").lower()
    h_name, h_port = split_host(host)
    return (
        name in allowed
        and name == h_name
        and (port or default) == (int(h_port) if h_port else default)
    )


# --- rate limits -------------------------------------------------------------------------------


@dataclass(frozen=True)
class RateLimit:
    """A token bucket: ``burst`` requests at once, then ``rate_per_s`` on average."""

    rate_per_s: float
    burst: int

    def __post_init__(self) -> None:
        if not self.rate_per_s > 0 or self.burst < 1:
            raise ValueError(f"rate limit {self}: expected rate_per_s > 0 and burst >= 1")


class RateLimiter:
    """Token buckets by key (an account, a client address), at most ``max_keys`` remembered."""

    def __init__(self, limit: RateLimit, max_keys: int = 4096) -> None:
        self.limit = limit
        self.max_keys = max_keys
        self._buckets: OrderedDict[str, tuple[float, float]] = OrderedDict()  # tokens, at_s

    def _tokens(self, key: str, now_s: float) -> float:
        tokens, at_s = self._buckets.get(key, (float(self.limit.burst), now_s))
        elapsed_s = max(0.0, now_s - at_s)  # a clock that went back refills nothing
        return min(float(self.limit.burst), tokens + elapsed_s * self.limit.rate_per_s)

    def retry_after_s(self, key: str, now_s: float) -> float:
        """0 when ``key`` may go now, else the seconds until it may."""
        tokens = self._tokens(key, now_s)
        return 0.0 if tokens >= 1.0 else (1.0 - tokens) / self.limit.rate_per_s

    def take(self, key: str, now_s: float) -> None:
        tokens = self._tokens(key, now_s) - 1.0
        self._buckets[key] = (tokens, now_s)
        self._buckets.move_to_end(key)
        while len(self._buckets) > self.max_keys:
            self._buckets.popitem(last=False)  # the least recently used: it had the most refill


def take_all(limiters: list[tuple[RateLimiter, str]], now_s: float) -> float:
    """Take one token from every (limiter, key) if all have one: 0.0; else the wait, none taken."""
    wait = max(lim.retry_after_s(key, now_s) for lim, key in limiters)
    if wait == 0.0:
        for lim, key in limiters:
            lim.take(key, now_s)
    return wait


# --- sessions ----------------------------------------------------------------------------------


@dataclass
class Session:
    token: str
    account: str
    role: Role
    csrf: str
    client: str
    created_s: float
    seen_s: float


@dataclass
class SessionStore:
    """Sessions in memory (an HMI restart logs everyone out), idle and absolute lifetimes."""

    idle_s: float = 1800.0
    max_age_s: float = 12 * 3600.0
    max_sessions: int = 256
    _sessions: OrderedDict[str, Session] = field(default_factory=OrderedDict)

    def create(self, account: str, role: Role, client: str, now_s: float) -> Session:
        s = Session(
            token=secrets.token_urlsafe(32),
            account=account,
            role=role,
            csrf=secrets.token_urlsafe(32),
            client=client,
            created_s=now_s,
            seen_s=now_s,
        )
        self._sessions[s.token] = s
        while len(self._sessions) > self.max_sessions:
            old = self._sessions.popitem(last=False)[1]
            logger.info(
                "session of %s dropped: more than %d sessions", old.account, self.max_sessions
            )
        return s

    def get(self, token: str | None, now_s: float) -> Session | None:
        """The live session of a cookie value; refreshes its idle time."""
        if not token:
            return None
        s = self._sessions.get(token)
        if s is None:
            return None
        if now_s - s.seen_s > self.idle_s or now_s - s.created_s > self.max_age_s:
            del self._sessions[token]
            return None
        s.seen_s = now_s
        self._sessions.move_to_end(token)
        return s

    def drop(self, token: str) -> None:
        self._sessions.pop(token, None)

    def drop_account(self, account: str) -> int:
        """End every session of ``account`` (deleted, role or password changed)."""
        tokens = [t for t, s in self._sessions.items() if s.account == account]
        for t in tokens:
            del self._sessions[t]
        return len(tokens)

    def __len__(self) -> int:
        return len(self._sessions)


def csrf_ok(session: Session, header: str | None) -> bool:
    return bool(header) and hmac.compare_digest(session.csrf.encode(), (header or "").encode())


# --- audit log ---------------------------------------------------------------------------------


class AuditLog:
    """Every request and refusal: JSON lines in a file (if given) and the last ``keep`` in memory.

    An entry: ``t_utc``, ``account`` (of the session, None without one: never a name typed into
    a form), ``role``, ``client`` (the TCP peer address), ``action`` (``METHOD /path``),
    ``result`` (``ok``, ``refused``, ``invalid``, ``rate-limited``, ``failed``, a command's
    outcome), ``status`` (HTTP), ``detail``, and for commands ``payload``.
    """

    def __init__(self, path: Path | None, keep: int = 500) -> None:
        self.path = path
        self.recent: deque[dict[str, Any]] = deque(maxlen=keep)

    def write(self, entry: dict[str, Any]) -> None:
        self.recent.appendleft(entry)
        if self.path is None:
            return
        try:
            with self.path.open("a", encoding="utf-8") as fh:
                fh.write(json.dumps(entry) + "\n")
        except OSError as exc:
            logger.error("cannot append to the audit log %s: %s", self.path, exc.strerror)
