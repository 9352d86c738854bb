"""Between viser's message receive and its callbacks: per-client lanes, safety first.

Viser 1.1.1 runs the callbacks of every client's GUI messages in one FIFO
thread pool, after casting each value to the widget's type (``"7.25"`` and
``True`` become numbers): one client sending slider values at 500/s delayed
another client's Disarm by seconds, and its queued clicks ran on for minutes
after it left. The :class:`Dispatcher` takes over both ends, installed once
by :func:`groundstation.ui.server.start_server`:

1. **Every message a client sends is checked** on viser's event loop, before
   viser sees it. Uploads, forms, button holds, command-palette triggers and
   share-tunnel requests are refused (the station offers none of them). A GUI
   update must name a widget this client was given (or a shared one), change
   only its ``value``, and that value must already have the widget's type: a
   number for a number or slider (not a string, not a bool), a bool for a
   checkbox or button, a bounded string for text and choices. A refusal is
   one log line, at most one a second per client, with the count.
2. **Each client has a message budget** (a token bucket). Over it, a value
   update is parked, the newest per widget, and delivered when the budget
   allows; a click over it is dropped with its line. The safety widgets
   (:func:`mark_safety`: Disarm) never wait for the budget.
3. **Callbacks run in per-client lanes** (this object is the executor viser's
   ``GuiApi`` submits to). A safety widget's callback runs at once on its own
   thread, whatever else is queued. A value callback already waiting is not
   queued again (it reads the widget's newest value when it runs: latest
   wins, per widget, per client); clicks queue in order, a bounded number per
   client. Each client has at most one callback running and the workers take
   the clients in turn, so one client's flood or slow work cannot delay
   another's. When a client disconnects its waiting work is dropped.
"""

from __future__ import annotations

import asyncio
import collections
import inspect
import logging
import threading
import time
from collections.abc import Callable, Hashable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

import viser
from viser import _messages
from viser.infra import WebsockMessageHandler

logger = logging.getLogger(__name__)

__all__ = ["Dispatcher", "LaneStats", "mark_safety", "value_refusal"]

MESSAGE_RATE_HZ = 100.0  # a browser sends at most ~20 updates/s per widget being dragged
MESSAGE_BURST = 200
PENDING_MAX = 32  # waiting callbacks (clicks and distinct widgets) per client
PARKED_CLICKS_MAX = 8
TEXT_MAX_CHARS = 4096
WORKERS = 2
REFUSAL_LOG_S = 1.0

#: Messages a page of this station never needs to send; refused for every client.
REFUSED_MESSAGES: dict[type[Any], str] = {
    _messages.FileTransferStartUpload: "uploads are not accepted",
    _messages.FileTransferPart: "uploads are not accepted",
    _messages.GuiButtonHoldMessage: "button holds are not used",
    _messages.GuiFormSubmitMessage: "forms are not used",
    _messages.GuiFormDirtyMessage: "forms are not used",
    _messages.CommandTriggerMessage: "commands are not used",
    _messages.ShareUrlRequest: "share tunnels are off",
    _messages.ShareUrlDisconnect: "share tunnels are off",
}

# The safety widgets by uuid (-> the client that owns them, None for shared ones).
_SAFETY: dict[str, int | None] = {}
_SAFETY_LOCK = threading.Lock()


def mark_safety(handle: Any) -> Any:
    """Mark a widget whose callback stops the motors (Disarm): it bypasses every queue.

    Returns the handle, so it can wrap the ``add_button`` call.
    """
    impl = handle._impl
    owner = getattr(impl.gui_api, "_owner", None)
    client_id = owner.client_id if isinstance(owner, viser.ClientHandle) else None
    with _SAFETY_LOCK:
        _SAFETY[impl.uuid] = client_id
    return handle


def is_safety(uuid: str) -> bool:
    """True for a widget marked with :func:`mark_safety`."""
    with _SAFETY_LOCK:
        return uuid in _SAFETY


def _forget_safety(client_id: int) -> None:
    with _SAFETY_LOCK:
        for uuid in [u for u, c in _SAFETY.items() if c == client_id]:
            del _SAFETY[uuid]


def value_refusal(current: object, value: object) -> str | None:  # noqa: PLR0911 (one per type)
    """Why ``value`` cannot be a widget's new value when it holds ``current`` (None: it can)."""
    if isinstance(current, bool):
        return None if isinstance(value, bool) else "needs true/false"
    if isinstance(current, int | float):
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        return None if ok else "needs a number"
    if isinstance(current, str):
        if not isinstance(value, str):
            return "needs text"
        return None if len(value) <= TEXT_MAX_CHARS else f"text over {TEXT_MAX_CHARS} characters"
    if isinstance(current, tuple) and current:
        if not isinstance(value, list | tuple) or len(value) != len(current):
            return f"needs {len(current)} values"
        for c, v in zip(current, value, strict=True):
            reason = value_refusal(c, v)
            if reason is not None:
                return reason
        return None
    return "takes no value from a client"


def _describe(value: object) -> str:
    text = repr(value)
    return f"{type(value).__name__} {text[:40]}{'...' if len(text) > 40 else ''}"


class _Bucket:
    """Token bucket: ``rate_hz`` sustained, ``burst`` at once."""

    def __init__(self, rate_hz: float, burst: int, clock: Callable[[], float]) -> None:
        self.rate_hz = rate_hz
        self.burst = float(burst)
        self.tokens = float(burst)
        self._clock = clock
        self._t = clock()

    def take(self) -> bool:
        now = self._clock()
        self.tokens = min(self.burst, self.tokens + (now - self._t) * self.rate_hz)
        self._t = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


@dataclass(frozen=True, slots=True)
class LaneStats:
    """What one client's lane did (tests, the log line when it leaves)."""

    client_id: int
    accepted: int  # messages handed to viser
    refused: int  # messages refused by the checks
    parked: int  # value updates that waited for the budget (replaced ones included)
    dropped_rate: int  # clicks and other messages over the budget
    executed: int  # callbacks run
    coalesced: int  # callbacks not queued because one for the same widget was waiting
    dropped_full: int  # callbacks not queued: too much waiting
    dropped_disconnect: int  # callbacks dropped because the client left
    executed_after_close: int  # callbacks started after the client left (0: none ever)
    closed: bool


@dataclass(slots=True)
class _Job:
    key: Hashable
    fn: Callable[..., Any]
    args: tuple[Any, ...]
    future: Future[Any]
    what: str


@dataclass
class _Lane:
    client_id: int
    bucket: _Bucket
    jobs: collections.deque[_Job] = field(default_factory=collections.deque)
    waiting: set[Hashable] = field(default_factory=set)
    parked: collections.OrderedDict[Hashable, Any] = field(default_factory=collections.OrderedDict)
    flush_scheduled: bool = False
    busy: bool = False
    closed: bool = False
    accepted: int = 0
    refused: int = 0
    parked_count: int = 0
    dropped_rate: int = 0
    executed: int = 0
    coalesced: int = 0
    dropped_full: int = 0
    dropped_disconnect: int = 0
    executed_after_close: int = 0
    clicks: int = 0
    last_log_s: float = -1e9
    quiet: int = 0

    def stats(self) -> LaneStats:
        return LaneStats(
            self.client_id,
            self.accepted,
            self.refused,
            self.parked_count,
            self.dropped_rate,
            self.executed,
            self.coalesced,
            self.dropped_full,
            self.dropped_disconnect,
            self.executed_after_close,
            self.closed,
        )


@dataclass(frozen=True, slots=True)
class SafetyRun:
    """One safety callback: when its message reached the station, when it ran (monotonic s)."""

    client_id: int | None
    uuid: str
    received_s: float
    started_s: float
    done_s: float


class Dispatcher:
    """The per-client message gate and callback scheduler of one viser server.

    Use :meth:`install` once, before any client connects; :meth:`close` stops
    the threads (the server's ``stop`` does it).
    """

    def __init__(
        self,
        *,
        rate_hz: float = MESSAGE_RATE_HZ,
        burst: int = MESSAGE_BURST,
        pending_max: int = PENDING_MAX,
        workers: int = WORKERS,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.rate_hz = rate_hz
        self.burst = burst
        self.pending_max = pending_max
        self._clock = clock
        self._cv = threading.Condition()
        self._lanes: dict[int, _Lane] = {}
        self._closed_lanes: collections.deque[_Lane] = collections.deque(maxlen=64)
        self._ready: collections.deque[_Lane] = collections.deque()
        self._conns: dict[int, WebsockMessageHandler] = {}
        self._server: viser.ViserServer | None = None
        self._server_handle: Callable[[Any, Any], Any] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stopping = False
        self._received: dict[int, float] = {}  # safety message arrival by client (monotonic s)
        self._safety_queue: collections.deque[tuple[_Job, float]] = collections.deque()
        self._safety_waiting: set[Hashable] = set()
        self._safety_cv = threading.Condition()
        self.safety_runs: collections.deque[SafetyRun] = collections.deque(maxlen=256)
        self._threads = [
            threading.Thread(target=self._work, name=f"ui-lane-{i}", daemon=True)
            for i in range(workers)
        ]
        self._threads.append(threading.Thread(target=self._safety, name="ui-safety", daemon=True))
        for t in self._threads:
            t.start()

    # -- installing -------------------------------------------------------------------

    def install(self, server: viser.ViserServer) -> None:
        """Route ``server``'s client messages and GUI callbacks through this dispatcher."""
        ws = server._websock_server
        self._server = server
        self._loop = server._event_loop
        self._server_handle = ws._handle_incoming_message
        # Instance attributes shadow the method viser's receive loop calls for each message.
        ws._handle_incoming_message = self._on_message  # type: ignore[method-assign]
        server.gui._thread_executor = self  # type: ignore[assignment]

        async def on_connection(conn: Any) -> None:
            # Runs inline on the event loop before the client's first message is read.
            with self._cv:
                self._lanes[conn.client_id] = _Lane(
                    conn.client_id, _Bucket(self.rate_hz, self.burst, self._clock)
                )
                self._conns[conn.client_id] = conn
            conn._handle_incoming_message = _ignore  # delivered by _on_message instead

        async def on_disconnection(conn: Any) -> None:
            self._drop_lane(conn.client_id)

        ws.on_client_connect(on_connection)
        ws.on_client_disconnect(on_disconnection)

        @server.on_client_connect
        async def _(client: viser.ClientHandle) -> None:
            # Async: awaited before the station's own (pooled) connect callbacks build the
            # panel, so every callback of this client's widgets is submitted here.
            client.gui._thread_executor = self  # type: ignore[assignment]

    def close(self) -> None:
        """Stop the threads; waiting work is dropped."""
        with self._cv:
            self._stopping = True
            for lane in self._lanes.values():
                self._clear(lane)
            self._cv.notify_all()
        with self._safety_cv:
            self._safety_cv.notify_all()

    # -- the gate (viser's event loop) -----------------------------------------------

    async def _on_message(self, client_id: int, message: Any) -> None:
        lane = self._lanes.get(client_id)
        if lane is None or lane.closed:
            return
        received_s = self._clock()
        kind = type(message)
        reason = REFUSED_MESSAGES.get(kind)
        if reason is not None:
            self._refuse(lane, kind.__name__, reason)
            return
        if kind is _messages.GuiUpdateMessage:
            self._on_gui_update(lane, message, received_s)
            return
        if not lane.bucket.take():
            lane.dropped_rate += 1
            self._refuse(lane, kind.__name__, "over the message budget", count=False)
            return
        await self._deliver(lane, message)

    def _on_gui_update(self, lane: _Lane, message: Any, received_s: float) -> None:
        uuid = message.uuid
        handle = self._find_handle(lane.client_id, uuid)
        if handle is None:
            self._refuse(lane, "GuiUpdateMessage", f"no widget {str(uuid)[:40]!r} of this client")
            return
        label = getattr(handle, "label", None) or "widget"
        updates = message.updates
        if not isinstance(updates, dict) or set(updates) != {"value"}:
            keys = sorted(map(str, updates)) if isinstance(updates, dict) else updates
            self._refuse(
                lane, "GuiUpdateMessage", f"{label!r}: a client sets only value, not {keys}"
            )
            return
        value = updates["value"]
        reason = value_refusal(handle._impl.value, value)
        if reason is not None:
            self._refuse(lane, "GuiUpdateMessage", f"{label!r} {reason}, got {_describe(value)}")
            return
        loop = self._loop
        assert loop is not None
        if is_safety(uuid):
            self._received[lane.client_id] = received_s
            loop.create_task(self._deliver(lane, message))
            return
        click = bool(handle._impl.is_button)
        if not lane.parked and lane.bucket.take():
            loop.create_task(self._deliver(lane, message))
            return
        # Over the budget (or behind parked updates, which keep their order).
        if click:
            if lane.clicks >= PARKED_CLICKS_MAX:
                lane.dropped_rate += 1
                self._refuse(
                    lane, "GuiUpdateMessage", f"{label!r} clicked over the budget", count=False
                )
                return
            lane.clicks += 1
            lane.parked[("click", id(message))] = message
        else:
            lane.parked[uuid] = message  # replaces a parked one in its place: latest wins
        lane.parked_count += 1
        if not lane.flush_scheduled:
            lane.flush_scheduled = True
            loop.call_later(1.0 / self.rate_hz, self._flush_parked, lane)

    def _flush_parked(self, lane: _Lane) -> None:
        lane.flush_scheduled = False
        if lane.closed:
            lane.parked.clear()
            return
        loop = self._loop
        assert loop is not None
        while lane.parked and lane.bucket.take():
            key, message = lane.parked.popitem(last=False)
            if isinstance(key, tuple):
                lane.clicks -= 1
            loop.create_task(self._deliver(lane, message))
        if lane.parked:
            lane.flush_scheduled = True
            loop.call_later(1.0 / self.rate_hz, self._flush_parked, lane)

    async def _deliver(self, lane: _Lane, message: Any) -> None:
        if lane.closed:
            return
        lane.accepted += 1
        handle_server = self._server_handle
        assert handle_server is not None
        try:
            await handle_server(lane.client_id, message)
            conn = self._conns.get(lane.client_id)
            if conn is not None:
                await WebsockMessageHandler._handle_incoming_message(
                    conn,
                    lane.client_id,  # type: ignore[arg-type]
                    message,
                )
        except Exception as exc:  # viser's handlers assert on malformed input
            self._refuse(lane, type(message).__name__, f"viser could not take it ({exc!r:.80})")

    def _find_handle(self, client_id: int, uuid: object) -> Any:
        server = self._server
        if server is None or not isinstance(uuid, str):
            return None
        client = server._connected_clients.get(client_id)
        for gui in (client.gui if client is not None else None, server.gui):
            if gui is None:
                continue
            handle = gui._gui_input_handle_from_uuid.get(uuid)
            if handle is not None and not handle._impl.removed:
                return handle
        return None

    def _refuse(self, lane: _Lane, kind: str, reason: str, *, count: bool = True) -> None:
        if count:
            lane.refused += 1
        now = self._clock()
        if now - lane.last_log_s < REFUSAL_LOG_S:
            lane.quiet += 1
            return
        more = f" ({lane.quiet} more refused in the last second)" if lane.quiet else ""
        lane.last_log_s = now
        lane.quiet = 0
        logger.warning("client %d: refused %s: %s%s", lane.client_id, kind, reason, more)

    def _drop_lane(self, client_id: int) -> None:
        with self._cv:
            lane = self._lanes.pop(client_id, None)
            self._conns.pop(client_id, None)
            self._received.pop(client_id, None)
            if lane is None:
                return
            lane.closed = True
            lane.dropped_disconnect += len(lane.jobs)
            self._clear(lane)
            lane.parked.clear()
            self._closed_lanes.append(lane)
        _forget_safety(client_id)
        if lane.refused or lane.dropped_rate or lane.dropped_disconnect or lane.dropped_full:
            logger.warning(
                "client %d left: %d messages refused, %d dropped over the budget or queue, "
                "%d waiting callbacks dropped",
                client_id,
                lane.refused,
                lane.dropped_rate + lane.dropped_full,
                lane.dropped_disconnect,
            )

    def _clear(self, lane: _Lane) -> None:
        """Drop a lane's waiting jobs (caller holds the lock)."""
        for job in lane.jobs:
            job.future.set_result(None)
        lane.jobs.clear()
        lane.waiting.clear()
        if lane in self._ready:
            self._ready.remove(lane)

    # -- the executor (viser's GuiApi calls submit) ----------------------------------

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        """Schedule one callback (``concurrent.futures.Executor.submit``'s signature).

        The future never carries an exception (viser would print a traceback): a
        callback that raises is logged on one line.
        """
        future: Future[Any] = Future()
        if kwargs:
            args = (*args, kwargs)  # not used by viser; kept rather than lost
        event = args[0] if args else None
        target = getattr(event, "target", None)
        impl = getattr(target, "_impl", None)
        uuid = getattr(impl, "uuid", None)
        client_id = getattr(event, "client_id", None)
        what = getattr(target, "label", None) or getattr(fn, "__qualname__", "callback")
        if inspect.iscoroutinefunction(fn):  # viser awaits these itself; never here
            future.set_result(None)
            return future
        if isinstance(uuid, str) and is_safety(uuid):
            self._submit_safety(_Job((uuid, id(fn)), fn, args, future, str(what)), client_id)
            return future
        with self._cv:
            lane = self._lanes.get(client_id) if isinstance(client_id, int) else None
            if lane is None or lane.closed or self._stopping:
                future.set_result(None)  # its client is gone: nothing to do for it
                return future
            click = bool(getattr(impl, "is_button", False))
            key: Hashable = (uuid, id(fn)) if not click and uuid is not None else object()
            if key in lane.waiting:
                lane.coalesced += 1
                future.set_result(None)
                return future
            if len(lane.jobs) >= self.pending_max:
                lane.dropped_full += 1
                future.set_result(None)
                full = True
            else:
                full = False
                lane.jobs.append(_Job(key, fn, args, future, str(what)))
                lane.waiting.add(key)
                if not lane.busy and lane not in self._ready:
                    self._ready.append(lane)
                    self._cv.notify()
        if full:
            self._refuse(
                lane, "callback", f"{what!r}: {self.pending_max} already waiting", count=False
            )
        return future

    def _work(self) -> None:
        while True:
            with self._cv:
                while not self._ready and not self._stopping:
                    self._cv.wait()
                if self._stopping:
                    return
                lane = self._ready.popleft()
                job = lane.jobs.popleft()
                lane.waiting.discard(job.key)
                lane.busy = True
                if lane.closed:
                    lane.executed_after_close += 1
            self._run(job, lane.client_id)
            with self._cv:
                lane.busy = False
                lane.executed += 1
                if lane.jobs and not lane.closed:
                    self._ready.append(lane)  # to the back: the clients take turns
                    self._cv.notify()

    def _submit_safety(self, job: _Job, client_id: object) -> None:
        now = self._clock()
        received_s = self._received.get(client_id, now) if isinstance(client_id, int) else now
        with self._safety_cv:
            if job.key in self._safety_waiting:
                job.future.set_result(None)  # one waiting stop is as good as two
                return
            self._safety_waiting.add(job.key)
            self._safety_queue.append((job, received_s))
            self._safety_cv.notify()

    def _safety(self) -> None:
        while True:
            with self._safety_cv:
                while not self._safety_queue and not self._stopping:
                    self._safety_cv.wait()
                if self._stopping and not self._safety_queue:
                    return
                job, received_s = self._safety_queue.popleft()
                self._safety_waiting.discard(job.key)
            started_s = self._clock()
            event = job.args[0] if job.args else None
            client_id = getattr(event, "client_id", None)
            self._run(job, client_id)
            self.safety_runs.append(
                SafetyRun(client_id, str(job.key[0]), received_s, started_s, self._clock())  # type: ignore[index]
            )

    @staticmethod
    def _run(job: _Job, client_id: object) -> None:
        try:
            result = job.fn(*job.args)
        except Exception as exc:  # a bug in a callback: one line, the lane goes on
            logger.error("client %s: %s callback failed: %r", client_id, job.what, exc)
            job.future.set_result(None)
        else:
            job.future.set_result(result)

    # -- reading (tests, status) -----------------------------------------------------

    def client_count(self) -> int:
        """Clients connected now."""
        with self._cv:
            return len(self._lanes)

    def stats(self, client_id: int) -> LaneStats | None:
        """One client's counters (also for a client that left recently)."""
        with self._cv:
            lane = self._lanes.get(client_id)
            if lane is None:
                lane = next((x for x in self._closed_lanes if x.client_id == client_id), None)
            return lane.stats() if lane is not None else None


async def _ignore(_client_id: Any, _message: Any) -> None:
    """Stands in for a connection's own handler: the dispatcher delivers to it."""
