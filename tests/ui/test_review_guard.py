"""The review page (``groundstation replay``) behind the live station's guard and token.

A recorded session on a review server bound to 127.0.0.2 (another address
than the operator's loopback) with ``--allow-remote``: raw HTTP requests and
websockets with and without the token, as in the live station's proof tests.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.record.synthetic import SyntheticSession
from groundstation.ui.guard import TOKEN_COOKIE, TOKEN_ENV
from groundstation.ui.review.run import ReviewStation, run_replay_command
from groundstation.ui.server import UiError
from tests.proof.test_security import http_get, refused_status
from tests.proof.wsclient import WsClient
from tests.review.helpers import record

TOKEN = "rev1ew-t0ken-of-the-remote-replay"


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("review-guard")
    return record(folder / "a.mcap", SyntheticSession(duration_s=4.0, release_s=1.0, seed=3)).path


def test_a_remote_review_gives_nothing_without_its_token(recording: Path) -> None:
    with ReviewStation(
        recording, host="127.0.0.2", http_port=0, allow_remote=True, token=TOKEN
    ) as station:
        assert station.address is not None and station.server is not None
        port, base = station.address.port, station.address.base_url
        host = f"127.0.0.2:{port}"
        assert station.address.url == f"{base}/?token={TOKEN}"
        for path in ("/", "/?token=wrong", "/index.html"):
            status, _, body = http_get(("127.0.0.2", port), host, path=path)
            assert status == 401 and b"<html" not in body.lower(), path
        assert refused_status(base) == 401
        assert refused_status(base, headers={"Cookie": f"{TOKEN_COOKIE}=wrong"}) == 401
        assert station.server.get_clients() == {}
        # A foreign page in the operator's browser, even with the token: refused.
        assert refused_status(station.address.url, origin="http://evil.example") == 403
        # The printed URL: the page, framed by nobody, and the cookie for its websocket.
        status, headers, body = http_get(("127.0.0.2", port), host, path=f"/?token={TOKEN}")
        assert status == 200 and b"<html" in body.lower()
        assert headers["x-frame-options"] == "DENY"
        assert headers["set-cookie"] == (
            f"{TOKEN_COOKIE}={TOKEN}; Path=/; HttpOnly; SameSite=Strict"
        )
        client = WsClient(
            base, origin=f"http://{host}", headers={"Cookie": f"{TOKEN_COOKIE}={TOKEN}"}
        )
        try:
            assert len(client.wait_elements(3)) >= 3  # the review's controls arrive
        finally:
            client.close()


def test_replay_with_allow_remote_prints_a_url_with_a_token(
    recording: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delenv(TOKEN_ENV, raising=False)
    run_replay_command(
        recording,
        compare=None,
        host="127.0.0.2",
        http_port=0,
        allow_remote=True,
        align="release",
        duration_s=0.5,
    )
    err = capsys.readouterr().err
    url = re.search(r"on (http://127\.0\.0\.2:\d+/\?token=(\S+))", err)
    assert url is not None, err
    assert len(url.group(2)) == 32  # secrets.token_urlsafe(24)
    # The environment's token, and a token file's.
    monkeypatch.setenv(TOKEN_ENV, TOKEN)
    run_replay_command(
        recording,
        compare=None,
        host="127.0.0.2",
        http_port=0,
        allow_remote=True,
        align="release",
        duration_s=0.2,
    )
    assert f"?token={TOKEN}" in capsys.readouterr().err


def test_an_unusable_token_is_one_line(recording: Path, tmp_path: Path) -> None:
    short = tmp_path / "token"
    short.write_text("tooshort\n")
    with pytest.raises(UiError, match="8 characters; use 16 or more"):
        run_replay_command(
            recording,
            compare=None,
            host="127.0.0.2",
            http_port=0,
            allow_remote=True,
            align="release",
            duration_s=0.1,
            token_file=short,
        )


def test_replay_token_options_need_allow_remote() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "groundstation", "replay", "x.mcap", "--token-file", "t.txt"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2
    assert done.stderr == "groundstation: --token-file and --remote-name are for --allow-remote\n"
