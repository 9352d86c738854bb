"""Who acts in the live UI: one browser tab (a viser client), as the event log names it.

Every operator action the controller takes is logged with its operator (the
session's event log, so the recording's ``/log`` too). The operator of a
call is a context, not an argument: the page's callback runs the controller
inside :func:`acting_as`, and everything the controller logs on that thread
names it. The label is short and stable for the tab's connection: its viser
client id, and its remote address when it is not this machine (a loopback
address says nothing about who sat there).
"""

from __future__ import annotations

import contextlib
import ipaddress
from collections.abc import Iterator
from contextvars import ContextVar
from dataclasses import dataclass

__all__ = ["Operator", "acting_as", "action_line", "current_operator", "operator_of"]


@dataclass(frozen=True, slots=True)
class Operator:
    """One browser tab: its client id and, when remote, the address it came from."""

    client_id: int
    address: str | None = None  # None: loopback or unknown

    @property
    def label(self) -> str:
        """``client 3``, or ``client 3 from 192.168.1.20`` for a remote tab."""
        where = f" from {self.address}" if self.address else ""
        return f"client {self.client_id}{where}"


_CURRENT: ContextVar[Operator | None] = ContextVar("groundstation_operator", default=None)


@contextlib.contextmanager
def acting_as(operator: Operator | None) -> Iterator[None]:
    """Run the block as ``operator``: what the controller logs in it names them."""
    token = _CURRENT.set(operator)
    try:
        yield
    finally:
        _CURRENT.reset(token)


def current_operator() -> Operator | None:
    """The operator of the running call (None: the station itself, or not known)."""
    return _CURRENT.get()


def action_line(what: str, outcome: str, who: Operator | None = None) -> str:
    """The event-log text of one action: ``ARM by client 3: sent`` (``who``: the current one)."""
    who = who if who is not None else current_operator()
    by = f" by {who.label}" if who is not None else ""
    return f"{what}{by}: {outcome}"


def _remote(host: object) -> str | None:
    if not isinstance(host, str) or not host:
        return None
    try:
        if ipaddress.ip_address(host.split("%")[0]).is_loopback:
            return None
    except ValueError:
        return host  # a name, not an address: say it as it is
    return host


def operator_of(client: object) -> Operator:
    """The operator behind a viser ``ClientHandle``: its id, and its peer when not loopback.

    Viser keeps the peer only on the server's websocket connection (a private
    attribute): when that is not there, the operator is named by its id alone.
    """
    client_id = int(getattr(client, "client_id", -1))
    server = getattr(client, "_viser_server", None)
    ws = getattr(server, "_websock_server", None)
    connections = getattr(ws, "_live_connections", None)
    peer = connections.get(client_id) if isinstance(connections, dict) else None
    address = getattr(peer, "remote_address", None)
    host = address[0] if isinstance(address, tuple) and address else None
    return Operator(client_id, _remote(host))
