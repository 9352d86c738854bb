"""Who may open the UI: Host, Origin and token checks, token loading (no server needed)."""

from __future__ import annotations

from pathlib import Path

import pytest
from websockets.datastructures import Headers
from websockets.http11 import Request

from groundstation.ui.guard import TOKEN_COOKIE, Guard, TokenError, load_token, split_host

TOKEN = "k3y-0f-the-stat10n_abcdef"


def request(host: str | None, origin: str | None = None, path: str = "/", **extra: str) -> Request:
    headers = Headers()
    if host is not None:
        headers["Host"] = host
    if origin is not None:
        headers["Origin"] = origin
    for key, value in extra.items():
        headers[key.replace("_", "-")] = value
    return Request(path, headers)


def guard(*names: str, token: str | None = None) -> Guard:
    g = Guard(names, token=token)
    g.port = 8080
    return g


@pytest.mark.parametrize(
    ("value", "parsed"),
    [
        ("127.0.0.1:8080", ("127.0.0.1", 8080)),
        ("LocalHost:8080", ("localhost", 8080)),
        ("[::1]:8080", ("[::1]", 8080)),
        ("robot.local", ("robot.local", None)),
        ("[::1]", ("[::1]", None)),
        ("::1:8080", None),
        ("a:b", None),
        ("a:0", None),
        ("evil.example/x:8080", None),
        ("user@127.0.0.1:8080", None),
        ("", None),
    ],
)
def test_split_host(value: str, parsed: object) -> None:
    assert split_host(value) == parsed


@pytest.mark.parametrize(
    "host", ["127.0.0.1:8080", "localhost:8080", "[::1]:8080", "LOCALHOST:8080"]
)
def test_the_loopback_names_with_the_port_are_the_station(host: str) -> None:
    assert guard().check(request(host)) is None
    assert guard().check(request(host, origin=f"http://{host.lower()}")) is None


@pytest.mark.parametrize(
    ("host", "origin", "why"),
    [
        ("evil.example:8080", None, "Host"),  # DNS rebinding: the attacker's name
        ("127.0.0.1:8081", None, "Host"),  # another port is another origin
        ("127.0.0.1", None, "Host"),  # port 80 implied
        (None, None, "Host"),
        ("127.0.0.1:8080", "http://evil.example", "Origin"),
        ("127.0.0.1:8080", "http://localhost:8080", "Origin"),  # not the same origin
        ("127.0.0.1:8080", "http://127.0.0.1:9999", "Origin"),  # a page on another local port
        ("127.0.0.1:8080", "null", "Origin"),  # sandboxed frame, file://
        ("127.0.0.1:8080", "ws://127.0.0.1:8080", "Origin"),
    ],
)
def test_foreign_hosts_and_origins_are_refused(
    host: str | None, origin: str | None, why: str
) -> None:
    refusal = guard().check(request(host, origin))
    assert refusal is not None
    assert why in refusal.reason
    assert refusal.status in (400, 403)


def test_remote_names_and_the_address_reached_are_the_station() -> None:
    g = guard("robot-laptop.local", "192.168.1.20")
    assert g.check(request("robot-laptop.local:8080", "http://robot-laptop.local:8080")) is None
    assert g.check(request("192.168.1.20:8080")) is None
    assert g.check(request("10.0.0.7:8080")) is not None
    # A wildcard bind: the address this connection arrived on is this machine's.
    assert g.check(request("10.0.0.7:8080"), local_address=("10.0.0.7", 8080)) is None
    assert g.check(request("10.0.0.8:8080"), local_address=("10.0.0.7", 8080)) is not None


def test_with_a_token_every_request_needs_it() -> None:
    g = guard(token=TOKEN)
    refusal = g.check(request("127.0.0.1:8080"))
    assert refusal is not None and refusal.status == 401
    assert g.check(request("127.0.0.1:8080", path=f"/?token={TOKEN}")) is None
    assert g.check(request("127.0.0.1:8080", cookie=f"{TOKEN_COOKIE}={TOKEN}")) is None
    assert g.check(request("127.0.0.1:8080", path="/?token=wrong")) is not None
    assert g.check(request("127.0.0.1:8080", cookie=f"{TOKEN_COOKIE}=wrong")) is not None
    # The token does not excuse a foreign origin.
    assert g.check(request("127.0.0.1:8080", "http://evil.example", f"/?token={TOKEN}"))


def test_token_from_file_environment_or_new(tmp_path: Path) -> None:
    f = tmp_path / "token"
    f.write_text(TOKEN + "\nignored\n")
    assert load_token(f, {"GROUNDSTATION_TOKEN": "x" * 20}) == (TOKEN, "file")
    assert load_token(None, {"GROUNDSTATION_TOKEN": TOKEN}) == (TOKEN, "environment")
    new, source = load_token(None, {})
    assert source == "new" and len(new) >= 32
    assert load_token(None, {})[0] != new
    with pytest.raises(TokenError, match="16 or more"):
        load_token(None, {"GROUNDSTATION_TOKEN": "short"})
    f.write_text("has spaces in it and more\n")
    with pytest.raises(TokenError, match="URL-safe"):
        load_token(f, {})
    with pytest.raises(TokenError, match="cannot read the token file"):
        load_token(tmp_path / "missing", {})


def test_websockets_beyond_the_client_limit_are_refused() -> None:
    g = Guard(max_clients=2)
    g.port = 8080
    open_now = [0]
    g.clients_open = lambda: open_now[0]
    ws = {"upgrade": "websocket", "connection": "Upgrade"}
    assert g.check(request("127.0.0.1:8080", **ws)) is None
    open_now[0] = 2
    refusal = g.check(request("127.0.0.1:8080", **ws))
    assert refusal is not None and refusal.status == 503
    assert g.check(request("127.0.0.1:8080")) is None  # the page itself is still served
