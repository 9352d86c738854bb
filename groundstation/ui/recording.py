"""Start/stop recording from the page: a ``Recorder`` added to and removed from the session.

The state it reports is the recorder's own, never a guess: a recording that a
write error ended (a full disk, EIO, its directory removed) is shown as
failed, with the reason and the salvage command, as soon as the recorder
knows; Start then begins a new file (in another directory if the user gives
one); Stop and Download name only files that exist.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

from groundstation.errors import RecordError
from groundstation.record.recorder import Recorder, default_recording_path
from groundstation.record.summary import OPERATOR_SOURCE
from groundstation.session_types import RecordingStatus
from groundstation.ui.operators import action_line
from groundstation.ui.status import RecordingState

if TYPE_CHECKING:
    from collections.abc import Mapping

    from groundstation.robot.geometry import RobotGeometry
    from groundstation.session import Session

logger = logging.getLogger(__name__)


class SessionRecording:
    """One recording at a time into ``directory``, named by start time.

    Parameters
    ----------
    session : Session
        Whose frames are recorded (the recorder is one of its listeners).
    directory : Path
        Where ``session-YYYYmmdd-HHMMSS.mcap`` files go (created when needed);
        ``start(directory=...)`` changes it for this and later recordings.

    """

    def __init__(
        self,
        session: Session,
        directory: Path,
        *,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
        geometry: RobotGeometry | None = None,
    ) -> None:
        self._session = session
        self._dir = directory
        self._metadata = metadata  # each recording's robot (and sim) records
        self._geometry = geometry
        self._lock = threading.Lock()
        self._rec: Recorder | None = None
        self._started_s = 0.0
        self._last: Path | None = None
        self._failure: str | None = None

    @property
    def directory(self) -> Path:
        """Where the next recording goes."""
        with self._lock:
            return self._dir

    def start(self, directory: str | Path | None = None) -> Path:
        """Start a new recording (or return the running one's path).

        Parameters
        ----------
        directory : path, optional
            Record into this directory from now on (created when missing).

        Raises
        ------
        RecordError
            One line: the directory or the file cannot be created or written.

        """
        with self._lock:
            self._reap_locked()
            if self._rec is not None:
                return self._rec.path
            folder = self._dir
            if directory is not None and str(directory).strip():
                folder = Path(str(directory).strip()).expanduser()
            try:
                path = default_recording_path(folder)
            except OSError as exc:
                msg = f"cannot use {folder} for recordings: {exc.strerror or exc}"
                raise RecordError(msg) from None
            snap = self._session.snapshot()
            info: dict[str, object] = {"robot_port": snap.url}
            if snap.hello is not None:
                h = snap.hello
                info["firmware_version"] = f"{h.fw_major}.{h.fw_minor}.{h.fw_patch}"
            # The set the robot runs now comes first: a file started mid-session has its gains.
            rec = Recorder(
                path,
                info,
                on_failure=self._on_failure,
                metadata=self._metadata,
                geometry=self._geometry,
                params=self._session.params_state().applied,
            )
            self._dir = folder
            self._rec = rec
            self._failure = None
            self._started_s = time.monotonic()
            self._session.add_listener(rec)
            applied = self._session.params_state().applied
            if applied is not None:  # acknowledged while the recorder was being set up
                rec.params_in_effect(applied)
            self._session.set_recording_status(
                RecordingStatus(True, str(rec.part_path), time.time_ns(), 0, "")
            )
            # Into the file it starts: who started it (the session delivers it after this).
            self._session.emit(
                "info",
                OPERATOR_SOURCE,
                "record_start",
                action_line(f"recording {path.name}", "started"),
            )
            logger.info("recording to %s", path)
            return path

    def stop(self) -> Path | None:
        """Finish the running recording; returns the finished file (None: none, or it failed)."""
        with self._lock:
            self._reap_locked()
            rec = self._rec
            if rec is None:
                return None
            self._rec = None
            self._session.remove_listener(rec)
            final = rec.close()
            if rec.failure is not None:
                self._take_failure_locked(rec)
                return None
            self._last = final
            # In the session's log (the file is closed): who stopped it.
            self._session.emit(
                "info",
                OPERATOR_SOURCE,
                "record_stop",
                action_line(f"recording {final.name}", "stopped"),
            )
            self._session.set_recording_status(
                RecordingStatus(False, str(final), 0, rec.message_count, "")
            )
            logger.info("recording finished: %s (%d messages)", final, rec.message_count)
            return final

    def state(self) -> RecordingState:
        """File, size and duration of the running recording, or why the last one failed."""
        with self._lock:
            self._reap_locked()
            rec = self._rec
            last = self._last_existing_locked()
            folder = str(self._dir)
            if rec is None:
                return RecordingState(
                    last_file=str(last) if last else None,
                    failure=self._failure,
                    directory=folder,
                )
            try:
                size = rec.part_path.stat().st_size
            except OSError:
                size = 0
            return RecordingState(
                str(rec.part_path),
                size,
                time.monotonic() - self._started_s,
                str(last) if last else None,
                directory=folder,
            )

    def last_file(self) -> Path | None:
        """The last finished recording, if it still exists."""
        with self._lock:
            return self._last_existing_locked()

    def _last_existing_locked(self) -> Path | None:
        if self._last is not None and not self._last.exists():
            self._last = None  # removed or moved since: Download must not offer it
        return self._last

    def _on_failure(self, rec: Recorder) -> None:
        # From the recorder's thread: take it out now rather than at the next refresh. Never
        # wait: stop() may hold the lock while it joins that very thread (state() reaps too).
        if not self._lock.acquire(blocking=False):
            return
        try:
            if rec is self._rec:
                self._reap_locked()
        finally:
            self._lock.release()

    def _reap_locked(self) -> None:
        """Take a recording that a write error ended out of the session, keeping why."""
        rec = self._rec
        if rec is None or rec.failure is None:
            return
        self._rec = None
        self._session.remove_listener(rec)
        self._take_failure_locked(rec)

    def _take_failure_locked(self, rec: Recorder) -> None:
        reason = rec.failure_reason or rec.failure or "unknown error"
        if rec.part_path.exists():
            text = f"{reason}; salvage with: `groundstation salvage {rec.part_path}`"
        else:
            text = f"{reason}; nothing was kept (`{rec.part_path}` is gone)"
        self._failure = text
        self._session.set_recording_status(
            RecordingStatus(False, str(rec.part_path), 0, rec.message_count, rec.failure or "")
        )
