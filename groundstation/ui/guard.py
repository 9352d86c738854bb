"""Who may open the UI: its own origin and host names, and the token for remote use.

Viser 1.1.1 serves its page and its websocket from one ``websockets`` server
and looks at neither the ``Origin`` nor the ``Host`` of a request, so any page
the operator visits could open ``ws://127.0.0.1:PORT`` (a cross-site
websocket) and a DNS rebinding could read the page. Viser has no hook for
this; :func:`groundstation.ui.server.start_server` installs a
:class:`Guard` around the ``process_request``/``process_response`` of the
websockets server viser starts (see there).

A request is answered only when

- its ``Host`` is one of the station's own names with its port: the loopback
  names (``127.0.0.1``, ``localhost``, ``[::1]``), the address it is bound to,
  the address the connection arrived on, and the names given for remote use;
- its ``Origin``, when it has one (browsers always send it with a websocket),
  is ``http(s)://`` + that same ``Host``;
- with a token (remote use), it carries the token: ``?token=...`` in the URL,
  which also sets an HttpOnly, SameSite=Strict cookie, since viser's page opens
  its websocket on the page's URL without the query.

Anything else gets a short 4xx and nothing of the page or its state, and one
log line (at most one a second per reason and peer, with the count).
Every response carries ``X-Frame-Options: DENY`` and
``Content-Security-Policy: frame-ancestors 'none'``.
"""

from __future__ import annotations

import hmac
import http
import logging
import secrets
import threading
import time
from collections.abc import Awaitable, Callable, Iterable
from dataclasses import dataclass
from http.cookies import CookieError, SimpleCookie
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

from websockets.datastructures import Headers
from websockets.http11 import Request, Response

logger = logging.getLogger(__name__)

__all__ = [
    "LOOPBACK_NAMES",
    "SECURITY_HEADERS",
    "TOKEN_COOKIE",
    "TOKEN_ENV",
    "Guard",
    "TokenError",
    "load_token",
]

LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")
TOKEN_COOKIE = "groundstation_token"
TOKEN_QUERY = "token"
TOKEN_ENV = "GROUNDSTATION_TOKEN"
MIN_TOKEN_CHARS = 16
_TOKEN_ALPHABET = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_")
SECURITY_HEADERS = {
    "X-Frame-Options": "DENY",
    "Content-Security-Policy": "frame-ancestors 'none'",
    "X-Content-Type-Options": "nosniff",
    # The token may be in the page's URL: never hand it to another site.
    "Referrer-Policy": "no-referrer",
}
REFUSAL_LOG_S = 1.0

ProcessRequest = Callable[[Any, Request], "Response | Awaitable[Response | None] | None"]


class TokenError(ValueError):
    """A token from a file or the environment is unusable (one line)."""


def load_token(token_file: Path | None, environ: dict[str, str]) -> tuple[str, str]:
    """The remote-access token and where it came from: the file, the environment, or new.

    Raises
    ------
    TokenError
        The file cannot be read, or the token is too short or not URL-safe.

    """
    if token_file is not None:
        try:
            text = token_file.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            msg = f"cannot read the token file {token_file}: {getattr(exc, 'strerror', exc)}"
            raise TokenError(msg) from None
        lines = text.splitlines()
        return _checked(lines[0].strip() if lines else "", f"token file {token_file}"), "file"
    env = environ.get(TOKEN_ENV, "").strip()
    if env:
        return _checked(env, TOKEN_ENV), "environment"
    return secrets.token_urlsafe(24), "new"


def _checked(token: str, where: str) -> str:
    if len(token) < MIN_TOKEN_CHARS:
        msg = f"the {where} holds a token of {len(token)} characters; use {MIN_TOKEN_CHARS} or more"
        raise TokenError(msg)
    if not set(token) <= _TOKEN_ALPHABET:
        msg = f"the {where} holds characters other than A-Z a-z 0-9 - _ (URL-safe)"
        raise TokenError(msg)
    return token


def _bracket(host: str) -> str:
    host = host.lower().split("%")[0]
    return f"[{host}]" if ":" in host and not host.startswith("[") else host


def split_host(value: str) -> tuple[str, int | None] | None:  # noqa: PLR0911 (one per defect)
    """``("name", port)`` from a ``Host`` value (port None when absent); None if malformed."""
    value = value.strip().lower()
    if not value or any(c in value for c in " /\\@?#"):
        return None
    if value.startswith("["):
        end = value.find("]")
        if end < 0:
            return None
        name, rest = value[: end + 1], value[end + 1 :]
        if rest and not rest.startswith(":"):
            return None
        port_text = rest[1:] if rest else None
    elif ":" in value:
        name, _, port_text = value.rpartition(":")
        if ":" in name:
            return None
    else:
        name, port_text = value, None
    if port_text is None:
        return name, None
    if not port_text.isdigit() or not 0 < int(port_text) <= 65535:
        return None
    return name, int(port_text)


@dataclass(frozen=True, slots=True)
class Refusal:
    """Why a request gets nothing: the HTTP status, the peer's one line, the log's."""

    status: http.HTTPStatus
    reason: str


class Guard:
    """The request check installed in viser's websockets server.

    Parameters
    ----------
    names : iterable of str
        Host names the station answers to besides loopback (the bound address,
        ``--remote-name`` values); IPv6 addresses with or without brackets.
    token : str or None
        Required from every client when given (``--allow-remote``).
    max_clients : int
        Websockets open at once; each client costs a control panel, so more are
        refused (503) rather than let one page open hundreds.

    """

    def __init__(
        self, names: Iterable[str] = (), *, token: str | None = None, max_clients: int = 32
    ) -> None:
        self.names = frozenset(_bracket(n) for n in (*LOOPBACK_NAMES, *names) if n)
        self.token = token
        self.max_clients = max_clients
        self.clients_open: Callable[[], int] = lambda: 0  # set by the server's dispatcher
        self.port: int | None = None  # set once bound; until then everything is refused
        self.refused = 0
        self._lock = threading.Lock()
        self._last_log: dict[tuple[str, str], tuple[float, int]] = {}

    # -- the checks -------------------------------------------------------------------

    def check(  # noqa: PLR0911 (one return per rule, in the order they are checked)
        self, request: Request, local_address: object = None
    ) -> Refusal | None:
        """None when ``request`` may be answered, else why not."""
        hosts = request.headers.get_all("Host")
        if len(hosts) != 1:
            return Refusal(http.HTTPStatus.BAD_REQUEST, "needs exactly one Host header")
        host = split_host(hosts[0])
        if host is None or not self._own_host(host, local_address):
            return Refusal(http.HTTPStatus.FORBIDDEN, f"Host {hosts[0][:80]!r} is not this station")
        origins = request.headers.get_all("Origin")
        if len(origins) > 1:
            return Refusal(http.HTTPStatus.FORBIDDEN, "more than one Origin header")
        if origins and not self._same_origin(origins[0], host):
            return Refusal(
                http.HTTPStatus.FORBIDDEN, f"Origin {origins[0][:80]!r} is not this station's page"
            )
        if self.token is not None and not self._has_token(request):
            return Refusal(http.HTTPStatus.UNAUTHORIZED, "no valid token (open the printed URL)")
        upgrade = request.headers.get("Upgrade", "").lower() == "websocket"
        if upgrade and self.clients_open() >= self.max_clients:
            return Refusal(
                http.HTTPStatus.SERVICE_UNAVAILABLE, f"{self.max_clients} clients already connected"
            )
        return None

    def _own_host(self, host: tuple[str, int | None], local_address: object) -> bool:
        name, port = host
        if self.port is None or (port if port is not None else 80) != self.port:
            return False
        if name in self.names:
            return True
        # The address the client connected to is this machine's own (a wildcard bind).
        local = local_address[0] if isinstance(local_address, tuple) and local_address else None
        return isinstance(local, str) and _bracket(local) == name

    @staticmethod
    def _same_origin(origin: str, host: tuple[str, int | None]) -> bool:
        try:
            parts = urlsplit(origin)
            port = parts.port
        except ValueError:
            return False
        if parts.scheme not in ("http", "https") or parts.hostname is None:
            return False
        if parts.path not in ("", "/") or parts.query or parts.username is not None:
            return False
        default = 80 if parts.scheme == "http" else 443
        want_port = host[1] if host[1] is not None else 80
        return _bracket(parts.hostname) == host[0] and (port or default) == want_port

    def _has_token(self, request: Request) -> bool:
        assert self.token is not None
        return any(hmac.compare_digest(t, self.token) for t in _tokens_of(request))

    # -- the hooks --------------------------------------------------------------------

    def wrap_request(self, inner: ProcessRequest | None) -> ProcessRequest:
        """A ``process_request`` that checks first, then hands over to viser's."""

        def process_request(connection: Any, request: Request) -> Any:
            refusal = self.check(request, getattr(connection, "local_address", None))
            if refusal is not None:
                self._log_refusal(request, connection, refusal)
                return _plain(refusal.status, f"groundstation: refused: {refusal.reason}\n")
            return inner(connection, request) if inner is not None else None

        return process_request

    def process_response(self, _connection: Any, request: Request, response: Response) -> None:
        """Every response: no framing; a page opened with the token sets its cookie."""
        for key, value in SECURITY_HEADERS.items():
            response.headers[key] = value
        if (
            self.token is not None
            and response.status_code == http.HTTPStatus.OK
            and request.headers.get("Upgrade", "").lower() != "websocket"
            and self.token in _query_tokens(request)
        ):
            response.headers["Set-Cookie"] = (
                f"{TOKEN_COOKIE}={self.token}; Path=/; HttpOnly; SameSite=Strict"
            )
            response.headers["Cache-Control"] = "no-store"

    def _log_refusal(self, request: Request, connection: Any, refusal: Refusal) -> None:
        peer = getattr(connection, "remote_address", None)
        peer_ip = str(peer[0]) if isinstance(peer, tuple) and peer else "?"
        kind = "websocket" if request.headers.get("Upgrade", "").lower() == "websocket" else "GET"
        key = (peer_ip, refusal.reason)
        now = time.monotonic()
        with self._lock:
            self.refused += 1
            last, quiet = self._last_log.get(key, (-1e9, 0))
            if now - last < REFUSAL_LOG_S:
                self._last_log[key] = (last, quiet + 1)
                return
            if len(self._last_log) > 256:  # bounded: a scan of many peers cannot grow it
                self._last_log.clear()
            self._last_log[key] = (now, 0)
        more = f" ({quiet} more like it in the last second)" if quiet else ""
        logger.warning("refused a %s from %s: %s%s", kind, peer_ip, refusal.reason, more)


def _query_tokens(request: Request) -> list[str]:
    try:
        return parse_qs(urlsplit(request.path).query).get(TOKEN_QUERY, [])
    except ValueError:
        return []


def _tokens_of(request: Request) -> list[str]:
    found = _query_tokens(request)
    for header in request.headers.get_all("Cookie"):
        cookie = SimpleCookie()
        try:
            cookie.load(header)
        except CookieError:
            continue
        if TOKEN_COOKIE in cookie:
            found.append(cookie[TOKEN_COOKIE].value)
    return found


def _plain(status: http.HTTPStatus, text: str) -> Response:
    body = text.encode()
    headers = Headers(
        {
            "Content-Type": "text/plain; charset=utf-8",
            "Content-Length": str(len(body)),
            "Connection": "close",
        }
    )
    return Response(status.value, status.phrase, headers, body)
