"""Starting the viser server safely: loopback by default, a busy port is an error.

Viser 1.1.1 binds 0.0.0.0 unless told otherwise and, when the port is busy,
silently moves to the next free one (VISER-NOTES.md). A dashboard that can
arm motors must not appear on every interface by accident, and a user who
typed ``--http-port 8080`` must not be left looking at another program on
8080: both are refused here with one line.

This is also the one place where the station reaches into viser's transport,
which has no hooks for it (viser 1.1.1):

- while viser builds its server, ``websockets.asyncio.server.serve`` is
  wrapped so that the server viser starts gets the :class:`~groundstation.ui.guard.Guard`
  as ``process_request``/``process_response`` (Origin, Host, token, the
  no-framing headers), a 1 MiB message limit instead of viser's 50 MB, and a
  handler that turns a message viser cannot decode into one log line;
- the :class:`~groundstation.ui.dispatch.Dispatcher` replaces viser's
  per-message handler and the GUI callback executor (per-client lanes, the
  type check, safety widgets first);
- viser's share-tunnel handler is removed.
"""

from __future__ import annotations

import contextlib
import io
import ipaddress
import logging
import socket
import threading
import weakref
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any
from urllib.parse import quote

import viser
import websockets.asyncio.server

from groundstation.errors import GroundstationError
from groundstation.ui.dispatch import Dispatcher
from groundstation.ui.guard import TOKEN_QUERY, Guard

logger = logging.getLogger(__name__)

__all__ = [
    "Served",
    "ServerAddress",
    "UiError",
    "is_loopback",
    "remote_host_refusal",
    "served",
    "start_server",
]

MAX_MESSAGE_BYTES = 1 << 20  # a page sends small messages; uploads are refused anyway
WILDCARD_HOSTS = ("0.0.0.0", "::", "")


class UiError(GroundstationError, OSError):
    """The web UI cannot be served as asked (busy port, refused host)."""


@dataclass(frozen=True, slots=True)
class ServerAddress:
    """Where the UI is actually served."""

    host: str
    port: int
    token: str | None = None

    @property
    def base_url(self) -> str:
        """``http://host:port`` (IPv6 hosts in brackets), without the token."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}"

    @property
    def url(self) -> str:
        """The URL to open: with ``/?token=...`` when the station needs its token."""
        if self.token is None:
            return self.base_url
        return f"{self.base_url}/?{TOKEN_QUERY}={quote(self.token)}"


@dataclass(frozen=True, slots=True)
class Served:
    """The station's parts installed in one viser server."""

    guard: Guard
    dispatcher: Dispatcher


_SERVED: weakref.WeakKeyDictionary[viser.ViserServer, Served] = weakref.WeakKeyDictionary()
_SERVE_PATCH = threading.Lock()


def served(server: viser.ViserServer) -> Served:
    """The guard and dispatcher :func:`start_server` installed in ``server``."""
    return _SERVED[server]


def remote_host_refusal(host: str) -> str:
    """The one line for a non-loopback ``--host`` without ``--allow-remote``."""
    return (
        f"--host {host} would expose the UI (which can arm the motors) beyond this "
        "machine; add --allow-remote to do it anyway"
    )


def is_loopback(host: str) -> bool:
    """True when ``host`` only reaches this machine (``localhost``, 127.0.0.0/8, ``::1``)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        # A name: loopback only if every address it resolves to is.
        try:
            infos = socket.getaddrinfo(host, None)
        except OSError:
            return False
        return bool(infos) and all(
            ipaddress.ip_address(str(info[4][0]).split("%")[0]).is_loopback for info in infos
        )


def start_server(
    host: str = "127.0.0.1",
    port: int = 8080,
    *,
    allow_remote: bool = False,
    token: str | None = None,
    remote_names: Iterable[str] = (),
) -> tuple[viser.ViserServer, ServerAddress]:
    """Start viser on exactly ``host:port`` or fail with one line.

    Parameters
    ----------
    host : str
        Interface to bind. Anything but loopback needs ``allow_remote``: viser
        has no authentication, and the page can arm the motors.
    port : int
        TCP port; 0 lets the OS choose (tests).
    allow_remote : bool
        Explicit opt-in for a non-loopback ``host``; a warning is logged.
    token : str, optional
        With ``allow_remote``: every client must bring it (URL query or the
        cookie the page sets); see :mod:`groundstation.ui.guard`.
    remote_names : iterable of str
        Host names (or addresses) remote browsers use for this machine; the
        ``Host`` header must be one of them, the bound address or a loopback name.

    Returns
    -------
    tuple of (viser.ViserServer, ServerAddress)
        The running server and the address it really listens on.

    Raises
    ------
    UiError
        The host needs ``allow_remote``, the port is busy or out of range, a
        token without ``allow_remote``.

    """
    if not 0 <= port <= 65535:
        msg = f"HTTP port {port} is out of range 0..65535"
        raise UiError(msg)
    if not is_loopback(host):
        if not allow_remote:
            raise UiError(remote_host_refusal(host))
        who = "anyone who can reach it and has the token" if token else "anyone who can reach it"
        logger.warning(
            "serving the UI on %s: %s can use it (viser has no authentication of its own; "
            "a live station can change gains and arm the robot: consider --read-only)",
            host,
            who,
        )
    if token is not None and not allow_remote:
        msg = "a token is only used with --allow-remote"
        raise UiError(msg)
    guard = Guard(_own_names(host, remote_names, remote=allow_remote), token=token)
    # Probe first: viser's own fallback would silently serve on port+1.
    if port != 0 and not _port_is_free(host, port):
        msg = f"HTTP port {port} is busy on {host} (another station or program uses it)"
        raise UiError(msg)
    try:
        # viser prints its own banner (with whatever port it ended up on) to stdout;
        # the CLI prints the checked address instead.
        with contextlib.redirect_stdout(io.StringIO()), _guarded_serve(guard):
            server = viser.ViserServer(host=host, port=port, verbose=False)
    except OSError as exc:
        msg = f"cannot serve the UI on {host}:{port}: {exc.strerror or exc}"
        raise UiError(msg) from None
    actual = server.get_port()
    if port not in (0, actual):
        # Lost a race with another program between the probe and the bind.
        server.stop()
        msg = f"HTTP port {port} is busy on {host} (viser moved to {actual}; stopped)"
        raise UiError(msg)
    guard.port = actual
    dispatcher = Dispatcher()
    dispatcher.install(server)
    guard.clients_open = dispatcher.client_count
    _SERVED[server] = Served(guard, dispatcher)
    stop = server.stop

    def stop_all() -> None:
        stop()
        dispatcher.close()

    server.stop = stop_all  # type: ignore[method-assign]
    server.gui.configure_theme(show_share_button=False, control_width="large")
    _refuse_share_tunnels(server)
    address = ServerAddress(host, actual, token)
    logger.info("UI on %s", address.base_url)
    return server, address


def _own_names(host: str, remote_names: Iterable[str], *, remote: bool) -> list[str]:
    """The Host names this station answers to besides loopback."""
    names = [n.strip() for n in remote_names if n.strip()]
    if host not in WILDCARD_HOSTS:
        names.append(host)
    elif remote:
        # Every interface: this machine's own names (its addresses are checked per
        # connection, as the address the client reached).
        names += [socket.gethostname(), socket.getfqdn()]
    return names


@contextlib.contextmanager
def _guarded_serve(guard: Guard) -> Iterator[None]:
    """While viser starts, its ``websockets`` server gets the guard and the limits.

    Viser calls ``websockets.asyncio.server.serve`` from its server thread before
    ``ViserServer()`` returns; only the call whose handler is viser's is changed.
    """
    original = websockets.asyncio.server.serve

    def serve(handler: Any, *args: Any, **kwargs: Any) -> Any:
        if getattr(handler, "__module__", "") != "viser.infra._infra":
            return original(handler, *args, **kwargs)
        kwargs["process_request"] = guard.wrap_request(kwargs.get("process_request"))
        kwargs["process_response"] = guard.process_response
        kwargs["max_size"] = MAX_MESSAGE_BYTES
        return original(_one_line_on_error(handler), *args, **kwargs)

    with _SERVE_PATCH:
        websockets.asyncio.server.serve = serve  # type: ignore[misc,assignment]
        try:
            yield
        finally:
            websockets.asyncio.server.serve = original  # type: ignore[misc]


def _one_line_on_error(handler: Any) -> Any:
    """Viser's connection handler, with a message it cannot decode as one log line.

    Viser's receive loop ends the connection on such a message; websockets would
    then log the exception with its traceback.
    """

    async def handle(connection: Any) -> None:
        try:
            await handler(connection)
        except Exception as exc:
            peer = getattr(connection, "remote_address", None)
            who = peer[0] if isinstance(peer, tuple) and peer else "?"
            logger.warning(
                "closed the websocket of %s: a message viser cannot read (%s: %.80s)",
                who,
                type(exc).__name__,
                exc,
            )

    return handle


def _refuse_share_tunnels(server: viser.ViserServer) -> None:
    """Drop viser's ShareUrlRequest handler: no client may publish this UI.

    Hiding the share button is only cosmetic: viser 1.1.1 still answers a
    ShareUrlRequest from any client (a read-only viewer included) by opening a
    public tunnel through share.viser.studio, which would expose the controls
    of a robot with motors. There is no public API to turn it off.
    """
    from viser import _messages

    websock = server._websock_server
    if _messages.ShareUrlRequest in websock._incoming_handlers:
        websock.unregister_handler(_messages.ShareUrlRequest)


def _port_is_free(host: str, port: int) -> bool:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        # The same option websockets/asyncio use, so TIME_WAIT does not count as busy.
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError:
            return False
    return True
