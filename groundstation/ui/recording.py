"""Start/stop recording from the page: a ``Recorder`` added to and removed from the session."""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

from groundstation.record.recorder import Recorder
from groundstation.session_types import RecordingStatus
from groundstation.ui.status import RecordingState

if TYPE_CHECKING:
    from groundstation.session import Session

logger = logging.getLogger(__name__)


class SessionRecording:
    """One recording at a time into ``directory``, named by start time.

    Parameters
    ----------
    session : Session
        Whose frames are recorded (the recorder is one of its listeners).
    directory : Path
        Where ``session-YYYYmmdd-HHMMSS.mcap`` files go (created when needed).

    """

    def __init__(self, session: Session, directory: Path) -> None:
        self._session = session
        self._dir = directory
        self._lock = threading.Lock()
        self._rec: Recorder | None = None
        self._started_s = 0.0
        self._last: Path | None = None

    def start(self) -> Path:
        """Start a new recording (or return the running one's path)."""
        with self._lock:
            if self._rec is not None:
                return self._rec.path
            stamp = time.strftime("%Y%m%d-%H%M%S")
            path = self._dir / f"session-{stamp}.mcap"
            n = 1
            while path.exists() or path.with_name(path.name + ".part").exists():
                n += 1
                path = self._dir / f"session-{stamp}-{n}.mcap"
            snap = self._session.snapshot()
            info: dict[str, object] = {"robot_port": snap.url}
            if snap.hello is not None:
                h = snap.hello
                info["firmware_version"] = f"{h.fw_major}.{h.fw_minor}.{h.fw_patch}"
            rec = Recorder(path, info)
            self._rec = rec
            self._started_s = time.monotonic()
            self._session.add_listener(rec)
            self._session.set_recording_status(
                RecordingStatus(True, str(rec.part_path), time.time_ns(), 0, "")
            )
            logger.info("recording to %s", path)
            return path

    def stop(self) -> Path | None:
        """Finish the running recording; returns the finished file."""
        with self._lock:
            rec = self._rec
            if rec is None:
                return None
            self._rec = None
            self._session.remove_listener(rec)
            final = rec.close()
            self._last = final
            self._session.set_recording_status(
                RecordingStatus(False, str(final), 0, rec.message_count, "")
            )
            logger.info("recording finished: %s (%d messages)", final, rec.message_count)
            return final

    def state(self) -> RecordingState:
        """File, size and duration of the running recording."""
        with self._lock:
            rec = self._rec
            last = str(self._last) if self._last else None
            if rec is None:
                return RecordingState(last_file=last)
            try:
                size = rec.part_path.stat().st_size
            except OSError:
                size = 0
            return RecordingState(
                str(rec.part_path), size, time.monotonic() - self._started_s, last
            )

    def last_file(self) -> Path | None:
        """The last finished recording."""
        with self._lock:
            return self._last
