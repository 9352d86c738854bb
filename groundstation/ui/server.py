"""Starting the viser server safely: loopback by default, a busy port is an error.

Viser 1.1.1 binds 0.0.0.0 unless told otherwise and, when the port is busy,
silently moves to the next free one (VISER-NOTES.md). A dashboard that can
arm motors must not appear on every interface by accident, and a user who
typed ``--http-port 8080`` must not be left looking at another program on
8080: both are refused here with one line.
"""

from __future__ import annotations

import contextlib
import io
import ipaddress
import logging
import socket
from dataclasses import dataclass

import viser

from groundstation.errors import GroundstationError

logger = logging.getLogger(__name__)

__all__ = ["ServerAddress", "UiError", "is_loopback", "start_server"]


class UiError(GroundstationError, OSError):
    """The web UI cannot be served as asked (busy port, refused host)."""


@dataclass(frozen=True, slots=True)
class ServerAddress:
    """Where the UI is actually served."""

    host: str
    port: int

    @property
    def url(self) -> str:
        """The URL to open (IPv6 hosts in brackets)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}"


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
    host: str = "127.0.0.1", port: int = 8080, *, allow_remote: bool = False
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

    Returns
    -------
    tuple of (viser.ViserServer, ServerAddress)
        The running server and the address it really listens on.

    Raises
    ------
    UiError
        The host needs ``allow_remote``, the port is busy or out of range.

    """
    if not 0 <= port <= 65535:
        msg = f"HTTP port {port} is out of range 0..65535"
        raise UiError(msg)
    if not is_loopback(host):
        if not allow_remote:
            msg = (
                f"--host {host} would expose the UI (which can arm the motors) beyond this "
                "machine; add --allow-remote to do it anyway"
            )
            raise UiError(msg)
        logger.warning(
            "serving the UI on %s: anyone who can reach it can change gains and arm the robot "
            "(viser has no authentication; consider --read-only)",
            host,
        )
    # Probe first: viser's own fallback would silently serve on port+1.
    if port != 0 and not _port_is_free(host, port):
        msg = f"HTTP port {port} is busy on {host} (another station or program uses it)"
        raise UiError(msg)
    try:
        # viser prints its own banner (with whatever port it ended up on) to stdout;
        # the CLI prints the checked address instead.
        with contextlib.redirect_stdout(io.StringIO()):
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
    server.gui.configure_theme(show_share_button=False, control_width="large")
    _refuse_share_tunnels(server)
    address = ServerAddress(host, actual)
    logger.info("UI on %s", address.url)
    return server, address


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
