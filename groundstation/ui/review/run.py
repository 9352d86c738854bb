"""``groundstation replay FILE [--compare OTHER]``: serve the review page until Ctrl-C.

The review page is served by the same guarded server as the live station
(:func:`groundstation.ui.server.start_server`): its own origin and host names
only, never framed, and with ``--allow-remote`` every client must bring the
token (from ``--token-file``, else ``GROUNDSTATION_TOKEN``, else a new random
one), which the printed URL carries. A recording is the robot's whole session:
nobody who has not been given the URL gets a byte of it.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import threading
from pathlib import Path
from types import TracebackType
from typing import Self

import viser

from groundstation.review import ReviewFile, open_review
from groundstation.ui.guard import TokenError, load_token
from groundstation.ui.review.app import ReviewApp
from groundstation.ui.server import ServerAddress, UiError, start_server

__all__ = ["ReviewStation", "run_replay_command"]

logger = logging.getLogger(__name__)


class ReviewStation:
    """The files, the server and the page; closes everything it opened, in reverse order.

    Parameters
    ----------
    path : Path
        The recording.
    compare : Path, optional
        A second recording to overlay.
    host, http_port, allow_remote, token, remote_names
        As for :func:`groundstation.ui.server.start_server` (``http_port=0``: any free port;
        with ``allow_remote``, ``token`` is what every client must bring).
    align : str
        ``release`` or ``start``.

    """

    def __init__(
        self,
        path: Path,
        *,
        compare: Path | None = None,
        host: str = "127.0.0.1",
        http_port: int = 8080,
        allow_remote: bool = False,
        token: str | None = None,
        remote_names: tuple[str, ...] = (),
        align: str = "release",
    ) -> None:
        self.review: ReviewFile | None = None
        self.compare: ReviewFile | None = None
        self.server: viser.ViserServer | None = None
        self.app: ReviewApp | None = None
        self.address: ServerAddress | None = None
        try:
            # Files first: a bad file must fail before a port is taken.
            self.review = open_review(path)
            if compare is not None:
                self.compare = open_review(compare)
            self.server, self.address = start_server(
                host,
                http_port,
                allow_remote=allow_remote,
                token=token,
                remote_names=remote_names,
            )
            self.app = ReviewApp(self.server, self.review, compare=self.compare, align=align)
            self.app.start()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Stop the page, the server, then close the files (idempotent, never raises)."""
        if self.app is not None:
            self.app.stop()
        if self.server is not None:
            with contextlib.suppress(Exception):
                self.server.stop()
        for review in (self.compare, self.review):
            if review is not None:
                with contextlib.suppress(Exception):
                    review.close()
        self.app = None
        self.server = None
        self.review = self.compare = None

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def run_replay_command(
    path: Path,
    *,
    compare: Path | None,
    host: str,
    http_port: int,
    allow_remote: bool,
    align: str,
    duration_s: float | None = None,
    token_file: Path | None = None,
    remote_names: tuple[str, ...] = (),
) -> None:
    """Serve the review page until Ctrl-C (or ``duration_s``).

    With ``allow_remote`` every client needs a token: read from ``token_file``,
    else from the environment (``GROUNDSTATION_TOKEN``), else a new random one;
    the printed URL carries it.

    Raises
    ------
    GroundstationError
        One line: a missing/empty/foreign-beyond-repair file, a busy port, a refused host,
        an unusable token.

    """
    token: str | None = None
    if allow_remote:
        try:
            token, _source = load_token(token_file, dict(os.environ))
        except TokenError as exc:
            raise UiError(str(exc)) from None
    with ReviewStation(
        path,
        compare=compare,
        host=host,
        http_port=http_port,
        allow_remote=allow_remote,
        token=token,
        remote_names=remote_names,
        align=align,
    ) as station:
        assert station.address is not None and station.review is not None
        for note in station.review.recording.notes:
            sys.stderr.write(f"groundstation: note: {note}\n")
        extra = f" compared with {compare}" if compare is not None else ""
        sys.stderr.write(f"groundstation: replay of {path}{extra} on {station.address.url}\n")
        done = threading.Event()
        try:
            if duration_s is not None:
                done.wait(duration_s)
            else:
                while not done.wait(1.0):
                    pass
        except KeyboardInterrupt:
            sys.stderr.write("groundstation: stopping\n")
