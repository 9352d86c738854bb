"""One thread for the design previews, so that a slider drag never delays a command.

An LQR design (python-control's ``care``) takes milliseconds, more on a loaded
machine, and a slider sends a value for every pixel it moves. Run in viser's
callback pool, those designs queued in front of Arm and Disarm. Here each
request has a key (one per client and preview); a new request replaces the
waiting one of its key, so a drag computes only its newest value and every
stale preview is dropped unseen. Keys run in the order of their latest
request, one job at a time; nothing here imports viser.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Hashable

logger = logging.getLogger(__name__)

Job = Callable[[], object]


class PreviewWorker:
    """A single background thread running the newest job of each key.

    The thread starts with the first job and stops at :meth:`close`; a job that
    raises is logged on one line and the worker goes on.

    Attributes
    ----------
    ran, dropped : int
        Jobs run, and jobs replaced by a newer one of their key before they ran.

    """

    def __init__(self, *, name: str = "ui-preview") -> None:
        self._name = name
        self._cond = threading.Condition()
        self._jobs: dict[Hashable, Job] = {}  # insertion order = run order
        self._busy = False
        self._closed = False
        self._thread: threading.Thread | None = None
        self.ran = 0
        self.dropped = 0

    def submit(self, key: Hashable, job: Job) -> bool:
        """Queue ``job`` as the newest of ``key``; False once the worker is closed."""
        with self._cond:
            if self._closed:
                return False
            if self._jobs.pop(key, None) is not None:
                self.dropped += 1
            self._jobs[key] = job  # to the end: the newest request runs last
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
                self._thread.start()
            self._cond.notify()
        return True

    def discard(self, owner: Hashable) -> int:
        """Drop the waiting jobs whose key is ``owner`` or a tuple starting with it."""
        with self._cond:
            gone = [
                k
                for k in self._jobs
                if k == owner or (isinstance(k, tuple) and len(k) > 0 and k[0] == owner)
            ]
            for k in gone:
                del self._jobs[k]
            return len(gone)

    def pending(self) -> int:
        """Jobs waiting (not counting the one running)."""
        with self._cond:
            return len(self._jobs)

    def wait_idle(self, timeout_s: float) -> bool:
        """Block until nothing waits or runs; False after ``timeout_s``."""
        with self._cond:
            return self._cond.wait_for(lambda: not self._jobs and not self._busy, timeout_s)

    def close(self, timeout_s: float = 2.0) -> None:
        """Drop what waits, let a running job finish, stop the thread (idempotent)."""
        with self._cond:
            self._closed = True
            self._jobs.clear()
            self._cond.notify_all()
            thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout_s)

    def _run(self) -> None:
        while True:
            with self._cond:
                self._busy = False
                self._cond.notify_all()  # wait_idle
                while not self._jobs and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                key = next(iter(self._jobs))
                job = self._jobs.pop(key)
                self._busy = True
            try:
                job()
            except Exception as exc:  # a bug in one preview must not stop the others
                logger.error("preview %r failed: %s: %s", key, type(exc).__name__, exc)
                logger.debug("preview %r failed", key, exc_info=True)
            with self._cond:
                self.ran += 1
