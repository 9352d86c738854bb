"""The session recorder: a ``SessionListener`` that writes a crash-safe MCAP file.

Crash safety (measured in MCAP-NOTES.md): the file is written as
``NAME.mcap.part``; a background thread closes the open chunk and flushes it
to the OS every ``flush_interval_s`` (``Writer.flush()``), and fsyncs every
``fsync_interval_s``; so ``kill -9`` loses at most the last second, and
``salvage`` turns the ``.part`` into a valid file. ``close()`` (also on
``with`` exit, at interpreter exit, on Ctrl-C or SIGTERM once
``install_sigterm_handler`` ran) writes the overview attachment and the
summary, then renames the file to ``NAME.mcap``. A write error (a full
disk, EIO, the file or its directory removed) ends the recording at once:
it logs one line, ``failure`` says why with the salvage command,
``on_failure`` is called, and the ``.part`` keeps all that was flushed.

The robot's EVENT frames reach ``/log`` as the session's events (``on_event``):
the session owns their words (one line per fact, a fault with its name), so
the recorder does not write them a second time from the frame.

Topics, fields and units: ``_schemas.py`` and ARCHITECTURE.md. Frames:
``world`` -> ``base`` (the axle: wheel travel ``x_m`` along x, at wheel
radius height) -> ``body`` (pitch ``kf_angle_deg`` about y; positive tilts
the top towards +x). ``/tf`` is decimated to ``tf_rate_hz`` on the robot's
clock.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import json
import logging
import math
import os
import signal
import threading
import time
import weakref
from collections.abc import Callable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from types import FrameType, TracebackType
from typing import TYPE_CHECKING, Any, Final, Self

import msgspec
from mcap.records import Channel, Schema
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, IndexType, Writer

from groundstation import __version__ as STATION_VERSION
from groundstation.errors import RecordError
from groundstation.record._schemas import (
    TOPICS,
    FrameTransformMsg,
    ImuRecord,
    LinkRecord,
    LogMsg,
    ParamsRecord,
    Quaternion,
    TelemetryRecord,
    Time,
    TruthRecord,
    Vector3,
)
from groundstation.record.overview import OVERVIEW_MEDIA_TYPE, OVERVIEW_NAME, OverviewBuilder
from groundstation.robot.geometry import RobotGeometry
from protocol.messages import CommandAck, Hello, ParamAck, Params, Telemetry, params_hash
from protocol.spec import (
    MODE_NAMES,
    PROTOCOL_VERSION,
    SPEC_HASH,
    Command,
    CommandStatus,
    Fault,
    ParamSource,
    ParamStatus,
    ResetCause,
)

if TYPE_CHECKING:
    from groundstation.link.stats import LinkStats
    from groundstation.listener import SimTruth, StationEvent
    from protocol.codec import Received

__all__ = [
    "PART_SUFFIX",
    "Recorder",
    "default_recording_path",
    "install_sigterm_handler",
    "station_channels",
]

_log = logging.getLogger(__name__)

PART_SUFFIX: Final = ".part"
CHUNK_SIZE_BYTES: Final = 512 * 1024
"""Uncompressed bytes per chunk: about one second of the full topic mix."""

"""Not in the paper (assumed: a 25GA370-class hobby wheel)."""

PAPER_MODEL: Final[dict[str, float]] = {
    "M_kg": 0.285,
    "m_kg": 0.285,
    "l_m": 0.0565,
    "g_mps2": 9.8,
    "L_m": 0.113,
    "I_kgm2": 0.003639165,
}
"""The paper's Table 1, recorded when the caller gives no robot model."""

_NS: Final = 1_000_000_000
_U32: Final = 0xFFFFFFFF
_XDOT_TAU_S: Final = 0.02
"""Low-pass time constant of x_dot: one encoder count per 2 ms frame is 0.07 m/s."""

_LEVELS: Final[dict[str, int]] = {"debug": 1, "info": 2, "warning": 3, "error": 4}
_MODE_COLORS: Final[dict[str, tuple[float, float, float]]] = {
    "disarmed": (0.55, 0.55, 0.58),
    "calibrating": (0.95, 0.75, 0.2),
    "ready": (0.25, 0.5, 0.9),
    "armed": (0.2, 0.7, 0.3),
    "fault": (0.9, 0.2, 0.2),
}


def _enum_names(enum: type[Any]) -> dict[int, str]:
    return {int(member): member.name.lower() for member in enum}


_MODE: Final[dict[int, str]] = {int(k): v for k, v in MODE_NAMES.items()}
_FAULT: Final = _enum_names(Fault)
_COMMAND: Final = _enum_names(Command)
_COMMAND_STATUS: Final = _enum_names(CommandStatus)
_PARAM_STATUS: Final = _enum_names(ParamStatus)
_PARAM_SOURCE: Final = _enum_names(ParamSource)
_RESET_CAUSE: Final = _enum_names(ResetCause)
_PARAM_NAMES: Final = tuple(f.name for f in msgspec.structs.fields(Params))


def _name(table: dict[int, str], value: int) -> str:
    return table.get(value) or f"unknown_{value}"


def _time(t_ns: int) -> Time:
    return Time(t_ns // _NS, t_ns % _NS)


def station_channels() -> tuple[dict[int, Schema], dict[int, Channel]]:
    """The schemas and channels, with their ids, that every ``Recorder`` registers at start.

    Salvage gives them back to a recording whose first chunk (where the
    writer puts them) was damaged, so that its later messages keep their topics.
    """
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    for spec in TOPICS:
        schema = Schema(
            id=len(schemas) + 1, name=spec.schema_name, encoding="jsonschema", data=spec.schema
        )
        schemas[schema.id] = schema
        channel = Channel(
            id=len(channels) + 1,
            topic=spec.topic,
            message_encoding="json",
            schema_id=schema.id,
            metadata={},
        )
        channels[channel.id] = channel
    return schemas, channels


def default_recording_path(directory: str | os.PathLike[str], prefix: str = "session") -> Path:
    """A new, unused ``PREFIX-YYYYmmdd-HHMMSS.mcap`` path (UTC) in ``directory``.

    Parameters
    ----------
    directory : path
        Where recordings go (created if missing).
    prefix : str
        File name prefix.

    Returns
    -------
    Path
        A path for which neither the file nor its ``.part`` exists.

    """
    folder = Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    for n in range(1, 1000):
        name = f"{prefix}-{stamp}.mcap" if n == 1 else f"{prefix}-{stamp}-{n}.mcap"
        path = folder / name
        if not path.exists() and not path.with_name(path.name + PART_SUFFIX).exists():
            return path
    msg = f"no free recording name in {folder}"
    raise RecordError(msg)


_OPEN: weakref.WeakSet[Recorder] = weakref.WeakSet()


@atexit.register
def _close_open_recorders() -> None:
    for recorder in list(_OPEN):
        try:
            recorder.close()
        except RecordError as exc:
            _log.error("%s", exc)


def install_sigterm_handler() -> None:
    """Make SIGTERM raise ``SystemExit`` so that open recordings finish.

    Call once from the main thread of a program that records (the CLI does).
    Without it, SIGTERM ends the process without running ``finally`` blocks
    or ``atexit`` handlers and the file stays a ``.part``. A handler someone
    else installed is left alone.
    """
    if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        return

    def _raise(signum: int, frame: FrameType | None) -> None:
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, _raise)


class Recorder:
    """Records a session to MCAP; implements ``groundstation.listener.SessionListener``.

    Parameters
    ----------
    path : path
        The final file, ``NAME.mcap``; written as ``NAME.mcap.part`` until closed.
        Neither may exist unless ``overwrite``.
    session_info : mapping, optional
        The ``session`` metadata record: firmware version, parameter hash,
        robot model parameters and whatever else the caller knows. Values
        that are not strings are stored as JSON. ``station_version``,
        ``protocol_version``, ``spec_hash`` and (the paper's) ``robot_model``
        are filled in when missing.
    chunk_size : int
        Uncompressed bytes per MCAP chunk.
    flush_interval_s : float
        How often the open chunk is written out (bounds what a crash loses).
    fsync_interval_s : float
        How often the file is fsynced (power loss).
    tf_rate_hz : float
        ``/tf`` rate (robot clock); the other topics keep every frame.
    overwrite : bool
        Replace an existing file of that name.
    on_failure : callable, optional
        Called once (from the thread that met it, the lock not held) when a
        write error ends the recording early; ``failure`` then says why.
    metadata : mapping, optional
        More metadata records by name, each a mapping of strings: ``robot`` (``name``,
        ``toml``: the robot file's text) and, in simulation, ``sim`` (``motor_model``
        and the simulator's options).
    geometry : RobotGeometry, optional
        The robot's drawn shape for ``/scene`` (default: the default robot file's).
    params : Params, optional
        The set the robot runs when the recording starts (the session's applied
        set): the first ``/params`` message (request id 0), so that a recording
        started mid-session holds its gains from its first frame.

    Examples
    --------
    >>> with Recorder(tmp / "run.mcap", {"firmware_version": "1.0.0"}) as rec:  # doctest: +SKIP
    ...     session.add_listener(rec)

    """

    def __init__(  # noqa: PLR0915  (the per-frame state is set up in one place)
        self,
        path: str | os.PathLike[str],
        session_info: Mapping[str, object] | None = None,
        *,
        chunk_size: int = CHUNK_SIZE_BYTES,
        flush_interval_s: float = 1.0,
        fsync_interval_s: float = 5.0,
        tf_rate_hz: float = 50.0,
        overwrite: bool = False,
        on_failure: Callable[[Recorder], None] | None = None,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
        geometry: RobotGeometry | None = None,
        params: Params | None = None,
    ) -> None:
        final = Path(path)
        if final.suffix != ".mcap":
            msg = f"{final}: a recording's name must end in .mcap"
            raise RecordError(msg)
        self.path: Final = final
        self.part_path: Final = final.with_name(final.name + PART_SUFFIX)
        if not overwrite:
            for existing in (final, self.part_path):
                if existing.exists():
                    hint = " (salvage it first)" if existing is self.part_path else ""
                    msg = f"{existing} already exists{hint}"
                    raise RecordError(msg)
        try:
            final.parent.mkdir(parents=True, exist_ok=True)
            # "xb" unless overwriting: two recorders never share a file.
            self._file = self.part_path.open("wb" if overwrite else "xb")
        except OSError as exc:
            msg = f"cannot create {self.part_path}: {exc.strerror or exc}"
            raise RecordError(msg) from exc
        self._lock = threading.Lock()
        self._closed = False
        self._dirty = False
        self._error: BaseException | None = None
        self._failure: str | None = None
        self._failure_reason: str | None = None
        self._failure_pending = False
        self._on_failure = on_failure
        self._enc = msgspec.json.Encoder()
        self._encode = self._enc.encode
        self._overview = OverviewBuilder()
        self._flush_interval_s = flush_interval_s
        self._fsync_interval_s = fsync_interval_s
        self._tf_period_us = round(1e6 / tf_rate_hz)
        self.message_count = 0
        # Per-frame state.
        self._params = Params.defaults()
        self._set_geometry(self._params)
        self._prev_t_us: int | None = None
        self._prev_x_m = 0.0
        self._x_dot_mps = 0.0
        self._last_tf_us: int | None = None
        self._mode = ""
        self._last_scene_ns: int | None = None
        """Log time of the last /scene; None until the first message (the scene goes first)."""
        self._prev_seq: int | None = None
        self._seq_lost = 0
        self._seq_resyncs = 0
        self._last_hello: tuple[object, ...] | None = None
        self._last_uptime_ms = 0
        self._firmware: str | None = None
        self._param_hash: int | None = None
        self._params_written: int | None = None
        """Hash of the last ``/params`` written (a set already in the file is not repeated)."""
        self._session_info = self._session_metadata(session_info or {})
        # Further metadata records, e.g. ``robot`` (the robot file) and ``sim``.
        self._metadata = {name: dict(record) for name, record in (metadata or {}).items()}
        self._geometry = geometry if geometry is not None else RobotGeometry.default()
        try:
            self._writer = self._start()
            self._inode = os.fstat(self._file.fileno()).st_ino
        except (OSError, ValueError) as exc:
            with contextlib.suppress(OSError, ValueError):
                self._file.close()
            # Nothing was recorded yet: a file that cannot even take its header is no recording.
            with contextlib.suppress(OSError):
                self.part_path.unlink()
            msg = f"cannot write {self.part_path}: {_reason(exc)}"
            raise RecordError(msg) from exc
        self._stop = threading.Event()
        self._flusher = threading.Thread(
            target=self._flush_loop, name=f"recorder-flush:{final.name}", daemon=True
        )
        if params is not None:
            t_ns = time.time_ns()
            with self._lock:
                try:
                    self._params = params  # its wheel draws the scene
                    self._set_geometry(params)
                    self._write_scene(t_ns)
                    self._write_params(t_ns, 0, params_hash(params), params)
                except Exception as exc:
                    self._fail(exc)
        self._flusher.start()
        _OPEN.add(self)
        _log.info("recording to %s", self.part_path)

    # -- set-up -----------------------------------------------------------------------------

    @staticmethod
    def _session_metadata(info: Mapping[str, object]) -> dict[str, str]:
        data: dict[str, object] = {
            "station_version": STATION_VERSION,
            "protocol_version": PROTOCOL_VERSION,
            "spec_hash": f"0x{SPEC_HASH:08x}",
            "robot_model": PAPER_MODEL,
            "started_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        }
        data.update(info)
        return {k: v if isinstance(v, str) else json.dumps(v) for k, v in data.items()}

    def _start(self) -> Writer:
        writer = Writer(
            self._file,
            chunk_size=CHUNK_SIZE_BYTES,
            compression=CompressionType.ZSTD,
            index_types=IndexType.ALL,
            repeat_channels=True,
            repeat_schemas=True,
            use_chunking=True,
            use_statistics=True,
            use_summary_offsets=True,
            enable_crcs=True,
            enable_data_crcs=False,
        )
        writer.start(profile="", library=f"groundstation/{STATION_VERSION} {LIBRARY_IDENTIFIER}")
        writer.add_metadata("session", self._session_info)
        for name, record in self._metadata.items():
            writer.add_metadata(name, record)
        # Every channel goes into the first chunk: a channel registered later would
        # sit in a chunk that a crash can lose, orphaning its earlier messages.
        channels: dict[str, int] = {}
        for spec in TOPICS:
            schema_id = writer.register_schema(spec.schema_name, "jsonschema", spec.schema)
            channels[spec.topic] = writer.register_channel(spec.topic, "json", schema_id)
        # Salvage relies on these ids (station_channels) when the first chunk is lost.
        assert channels == {c.topic: c.id for c in station_channels()[1].values()}
        self._ch_tel = channels["/telemetry"]
        self._ch_imu = channels["/imu/raw"]
        self._ch_params = channels["/params"]
        self._ch_link = channels["/link"]
        self._ch_tf = channels["/tf"]
        self._ch_scene = channels["/scene"]
        self._ch_log = channels["/log"]
        self._ch_truth = channels["/sim/truth"]
        self._writer = writer
        self._add_message = writer.add_message
        self._overview_telemetry = self._overview.telemetry
        # Header and metadata reach the disk now; the channels go with the first chunk.
        _flush(writer)
        return writer

    def _set_geometry(self, params: Params) -> None:
        self._wheel_radius_m = float(params.wheel_radius_m)
        cpr = max(int(params.enc_cpr), 1)
        self._m_per_count = 2.0 * math.pi * self._wheel_radius_m / cpr

    # -- the listener interface -------------------------------------------------------------

    def on_received(self, t_ns: int, received: Received) -> None:
        """Every decoded frame from the robot (SessionListener)."""
        message = received.message
        with self._lock:
            if self._closed:
                return
            try:
                if self._last_scene_ns is None:
                    self._write_scene(t_ns)
                kind = type(message)
                seq = received.seq
                if kind is Telemetry:
                    self._telemetry(t_ns, seq, message)  # type: ignore[arg-type]
                    if seq == ((self._prev_seq or 0) + 1) & 0xFFFF:
                        self._prev_seq = seq  # the common case, without a call
                        return
                elif kind is Hello:
                    self._hello(t_ns, message)  # type: ignore[arg-type]
                elif kind is ParamAck:
                    self._param_ack(t_ns, message)  # type: ignore[arg-type]
                elif kind is CommandAck:
                    self._command_ack(t_ns, message)  # type: ignore[arg-type]
                self._sequence(seq)
            except Exception as exc:
                self._fail(exc)

    def on_event(self, t_ns: int, event: StationEvent) -> None:
        """A station-side event (SessionListener): one ``/log`` entry."""
        with self._lock:
            if self._closed:
                return
            try:
                if self._last_scene_ns is None:
                    self._write_scene(t_ns)
                level = _LEVELS.get(event.level, 0)
                self._write_log(t_ns, level, f"{event.source}.{event.code}", event.text)
            except Exception as exc:
                self._fail(exc)

    def on_link_stats(self, t_ns: int, stats: LinkStats) -> None:
        """Link statistics, once a second (SessionListener): one ``/link`` message."""
        with self._lock:
            if self._closed:
                return
            try:
                if self._last_scene_ns is None:
                    self._write_scene(t_ns)
                record = LinkRecord(
                    connected=stats.connected,
                    frames=stats.frames,
                    bytes=stats.bytes,
                    frames_per_s=stats.frames_per_s,
                    bytes_per_s=stats.bytes_per_s,
                    lost=stats.lost,
                    crc_errors=stats.crc_errors,
                    framing_errors=stats.framing_errors,
                    latency_ms_p50=stats.latency_ms_p50,
                    latency_ms_p99=stats.latency_ms_p99,
                    clock_offset_us=stats.clock_offset_us,
                    clock_drift_ppm=stats.clock_drift_ppm,
                    reconnects=stats.reconnects,
                    state=stats.state,
                    seq_gaps=stats.seq_gaps,
                    reboots=stats.reboots,
                    version_errors=stats.version_errors,
                    unknown_ids=stats.unknown_ids,
                    latency_ms_max=stats.latency_ms_max,
                )
                self._add(self._ch_link, t_ns, self._enc.encode(record))
                self._overview.link(
                    t_ns,
                    connected=stats.connected,
                    frames=stats.frames,
                    frames_per_s=stats.frames_per_s,
                    lost=stats.lost,
                    crc_errors=stats.crc_errors,
                    framing_errors=stats.framing_errors,
                    latency_ms_p50=stats.latency_ms_p50,
                    latency_ms_p99=stats.latency_ms_p99,
                )
                if t_ns - (self._last_scene_ns or 0) >= 10 * _NS:
                    # A periodic scene so that a viewer seeking anywhere finds the robot.
                    self._write_scene(t_ns)
            except Exception as exc:
                self._fail(exc)

    def on_truth(self, t_ns: int, truth: SimTruth) -> None:
        """The simulated plant's true state (SessionListener): one ``/sim/truth`` message."""
        with self._lock:
            if self._closed:
                return
            try:
                if self._last_scene_ns is None:
                    self._write_scene(t_ns)
                record = TruthRecord(
                    truth.t_sim_s,
                    truth.phi_deg,
                    truth.phi_dot_dps,
                    truth.x_m,
                    truth.x_dot_mps,
                    truth.i_left_a,
                    truth.i_right_a,
                    truth.v_batt_v,
                    truth.u_delivered_n,
                )
                # Per frame in simulation: skip _add.
                self._add_message(self._ch_truth, t_ns, self._encode(record), t_ns, 0)
                self.message_count += 1
                self._dirty = True
                self._overview.truth(t_ns, truth.phi_deg, truth.t_sim_s)
            except Exception as exc:
                self._fail(exc)

    def params_in_effect(self, params: Params) -> None:
        """Write ``params`` as ``/params`` (request id 0) unless it is the last set written.

        For the set the robot runs when the recording starts: called after the
        recorder joined the session, it catches an acknowledgement that arrived
        while the recorder was being set up (one the recorder did not see).
        """
        digest = params_hash(params)
        with self._lock:
            if self._closed or digest == self._params_written:
                return
            try:
                t_ns = time.time_ns()
                if self._last_scene_ns is None:
                    self._write_scene(t_ns)
                self._write_params(t_ns, 0, digest, params)
            except Exception as exc:
                self._fail(exc)
        self._notify_failure()

    # -- per message ------------------------------------------------------------------------

    def _add(self, channel: int, t_ns: int, data: bytes, sequence: int = 0) -> None:
        self._writer.add_message(channel, t_ns, data, t_ns, sequence)
        self.message_count += 1
        self._dirty = True

    def _sequence(self, seq: int) -> None:
        prev = self._prev_seq
        self._prev_seq = seq
        if prev is None:
            return
        gap = (seq - prev - 1) & 0xFFFF
        if gap == 0:
            return
        if gap < 1000:
            self._seq_lost += gap
        else:
            # A reboot restarts the counter: not a loss.
            self._seq_resyncs += 1

    def _telemetry(self, t_ns: int, seq: int, m: Telemetry) -> None:
        # Runs 500 times a second: locals instead of repeated attribute loads, and the
        # two messages go straight to the writer (no _add call).
        mode = _MODE.get(m.mode) or f"unknown_{m.mode}"
        t_us = m.t_us
        angle_deg = m.kf_angle_deg
        u = m.u
        j = m.J
        enc_left = m.enc_left
        enc_right = m.enc_right
        x_m = (enc_left + enc_right) * 0.5 * self._m_per_count
        x_dot = self._x_dot_mps
        prev_t_us = self._prev_t_us
        if prev_t_us is not None:
            dt_s = ((t_us - prev_t_us) & _U32) * 1e-6
            if 0.0 < dt_s < 1.0:
                raw = (x_m - self._prev_x_m) / dt_s
                x_dot += (raw - x_dot) * (dt_s / (_XDOT_TAU_S + dt_s))
                self._x_dot_mps = x_dot
        self._prev_t_us = t_us
        self._prev_x_m = x_m
        encode = self._encode
        add = self._add_message
        record = TelemetryRecord(
            seq,
            t_us,
            m.acc_angle_deg,
            m.gyro_rate_dps,
            angle_deg,
            m.kf_bias_dps,
            u,
            j,
            mode,
            _FAULT.get(m.fault) or f"unknown_{m.fault}",
            enc_left,
            enc_right,
            x_m,
            x_dot,
            m.loop_us,
            m.overruns,
            m.tx_dropped,
            m.drive_sat,
            m.batt_mv,
            m.duty_left,
            m.duty_right,
        )
        add(self._ch_tel, t_ns, encode(record), t_ns, seq)
        imu = ImuRecord(seq, t_us, m.ax, m.ay, m.az, m.gx, m.gy, m.gz)
        add(self._ch_imu, t_ns, encode(imu), t_ns, seq)
        self.message_count += 2
        self._dirty = True
        self._overview_telemetry(t_ns, angle_deg, u, j, mode, x_m)
        last_tf = self._last_tf_us
        if last_tf is None or ((t_us - last_tf) & _U32) >= self._tf_period_us:
            self._last_tf_us = t_us
            self._write_tf(t_ns, x_m, angle_deg)
        if mode != self._mode:
            self._mode = mode
            self._write_scene(t_ns)

    def _write_tf(self, t_ns: int, x_m: float, angle_deg: float) -> None:
        stamp = _time(t_ns)
        half = math.radians(angle_deg) * 0.5
        enc = self._enc.encode
        self._add(
            self._ch_tf,
            t_ns,
            enc(
                FrameTransformMsg(
                    stamp,
                    "world",
                    "base",
                    Vector3(x_m, 0.0, self._wheel_radius_m),
                    Quaternion(0.0, 0.0, 0.0, 1.0),
                )
            ),
        )
        self._add(
            self._ch_tf,
            t_ns,
            enc(
                FrameTransformMsg(
                    stamp,
                    "base",
                    "body",
                    Vector3(0.0, 0.0, 0.0),
                    Quaternion(0.0, math.sin(half), 0.0, math.cos(half)),
                )
            ),
        )

    def _write_scene(self, t_ns: int) -> None:
        self._last_scene_ns = t_ns
        stamp = {"sec": t_ns // _NS, "nsec": t_ns % _NS}
        r, g, b = _MODE_COLORS.get(self._mode, _MODE_COLORS["disarmed"])
        identity = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
        # Cylinders' axes are z: turn them 90 deg about x so that they lie along the axle (y).
        axle = {"x": math.sqrt(0.5), "y": 0.0, "z": 0.0, "w": math.sqrt(0.5)}
        radius = self._wheel_radius_m
        shape = self._geometry
        wheel_y = shape.body_width_m / 2 + shape.wheel_width_m / 2

        def entity(frame: str, ident: str, **primitives: list[dict[str, Any]]) -> dict[str, Any]:
            lists = {
                kind: primitives.get(kind, [])
                for kind in (
                    "arrows",
                    "cubes",
                    "spheres",
                    "cylinders",
                    "lines",
                    "triangles",
                    "texts",
                    "models",
                )
            }
            return {
                "timestamp": stamp,
                "frame_id": frame,
                "id": ident,
                "lifetime": {"sec": 0, "nsec": 0},
                "frame_locked": True,
                "metadata": [{"key": "mode", "value": self._mode or "unknown"}],
                **lists,
            }

        body = {
            "pose": {
                "position": {"x": 0.0, "y": 0.0, "z": shape.body_height_m / 2},
                "orientation": identity,
            },
            "size": {
                "x": shape.body_depth_m,
                "y": shape.body_width_m,
                "z": shape.body_height_m,
            },
            "color": {"r": r, "g": g, "b": b, "a": 0.9},
        }
        wheels = [
            {
                "pose": {
                    "position": {"x": 0.0, "y": side * wheel_y, "z": 0.0},
                    "orientation": axle,
                },
                "size": {"x": 2 * radius, "y": 2 * radius, "z": shape.wheel_width_m},
                "bottom_scale": 1.0,
                "top_scale": 1.0,
                "color": {"r": 0.15, "g": 0.15, "b": 0.15, "a": 1.0},
            }
            for side in (1.0, -1.0)
        ]
        update = {
            "deletions": [],
            "entities": [
                entity("body", "robot/body", cubes=[body]),
                entity("base", "robot/wheels", cylinders=wheels),
            ],
        }
        self._add(self._ch_scene, t_ns, self._enc.encode(update))

    def _write_log(self, t_ns: int, level: int, name: str, message: str) -> None:
        record = LogMsg(_time(t_ns), level, message, name, "", 0)
        self._add(self._ch_log, t_ns, self._enc.encode(record))
        self._overview.event(t_ns, level, name, message)

    def _hello(self, t_ns: int, m: Hello) -> None:
        firmware = f"{m.fw_major}.{m.fw_minor}.{m.fw_patch}"
        key = (
            firmware,
            m.proto_version,
            m.spec_hash,
            m.param_hash,
            m.param_source,
            m.reset_cause,
            m.loop_hz,
        )
        rebooted = m.uptime_ms < self._last_uptime_ms
        self._last_uptime_ms = m.uptime_ms
        if key == self._last_hello and not rebooted:
            return
        self._last_hello = key
        self._firmware = firmware
        self._param_hash = m.param_hash
        self._overview.firmware(firmware)
        text = (
            f"firmware {firmware}, protocol {m.proto_version}, spec 0x{m.spec_hash:08x}, "
            f"params 0x{m.param_hash:08x} from {_name(_PARAM_SOURCE, m.param_source)}, "
            f"reset {_name(_RESET_CAUSE, m.reset_cause)}, {m.loop_hz} Hz, "
            f"mode {_name(_MODE, m.mode)}, uptime {m.uptime_ms} ms"
        )
        self._write_log(t_ns, 2, "robot.hello", text)

    def _param_ack(self, t_ns: int, m: ParamAck) -> None:
        if m.status != ParamStatus.OK:
            field = _PARAM_NAMES[m.field] if m.field < len(_PARAM_NAMES) else "-"
            text = (
                f"parameters rejected: {_name(_PARAM_STATUS, m.status)} (field {field}), "
                f"request {m.request_id}"
            )
            self._write_log(t_ns, 3, "robot.param_ack", text)
            return
        self._write_params(t_ns, m.request_id, m.param_hash, m.params)

    def _write_params(self, t_ns: int, request_id: int, param_hash: int, p: Params) -> None:
        """One ``/params`` message: a set the robot acknowledged as applied."""
        record = ParamsRecord(
            request_id=request_id,
            status="ok",
            hash=param_hash,
            k1=p.k_phi,
            k2=p.k_phidot,
            q11=p.q_phi,
            q22=p.q_phidot,
            r=p.r,
            kf_q_angle=p.kf_q_angle,
            kf_q_bias=p.kf_q_bias,
            kf_r=p.kf_r,
            loop_hz=p.loop_hz,
            k_x=p.k_x,
            k_xdot=p.k_xdot,
            q_x=p.q_x,
            q_xdot=p.q_xdot,
            u_max=p.u_max,
            arm_window_deg=p.arm_window_deg,
            tilt_cutoff_deg=p.tilt_cutoff_deg,
            wheel_radius_m=p.wheel_radius_m,
            enc_cpr=p.enc_cpr,
            motor_r_ohm=p.motor_r_ohm,
            motor_kt_nm_per_a=p.motor_kt_nm_per_a,
            gear_ratio=p.gear_ratio,
            gear_eff=p.gear_eff,
            motor_friction_nm=p.motor_friction_nm,
            batt_v=p.batt_v,
            batt_divider=p.batt_divider,
            drive_drop_v=p.drive_drop_v,
            drive_mode=p.drive_mode,
            imu_mount=p.imu_mount,
            wiring_reversed=p.wiring_reversed,
            wiring_confirmed=p.wiring_confirmed,
            wheel_speed_max_mps=p.wheel_speed_max_mps,
            runaway_ms=p.runaway_ms,
            excite_amp_n=p.excite_amp_n,
            excite_bit_ms=p.excite_bit_ms,
            excite_seed=p.excite_seed,
        )
        self._add(self._ch_params, t_ns, self._enc.encode(record))
        self._param_hash = param_hash
        self._params_written = param_hash
        self._overview.params(t_ns, msgspec.structs.asdict(record))
        geometry_changed = (p.wheel_radius_m, p.enc_cpr) != (
            self._params.wheel_radius_m,
            self._params.enc_cpr,
        )
        self._params = p
        if geometry_changed:
            self._set_geometry(p)
            self._write_scene(t_ns)

    def _command_ack(self, t_ns: int, m: CommandAck) -> None:
        ok = m.status == CommandStatus.OK
        text = (
            f"command {_name(_COMMAND, m.command)}: {_name(_COMMAND_STATUS, m.status)}, "
            f"mode {_name(_MODE, m.mode)} (request {m.request_id})"
        )
        level = 1 if m.command == Command.PING and ok else (2 if ok else 3)
        self._write_log(t_ns, level, "robot.command_ack", text)

    # -- flushing, closing ------------------------------------------------------------------

    def _flush_loop(self) -> None:
        last_sync = time.monotonic()
        while not self._stop.wait(self._flush_interval_s):
            with self._lock:
                if self._closed:
                    break  # closed, or failed in another thread: the failure is told below
                try:
                    if self._dirty:
                        _flush(self._writer)
                        self._dirty = False
                    self._check_file()
                except Exception as exc:
                    self._fail(exc)
                    break
                fileno = self._file.fileno()
            now = time.monotonic()
            if now - last_sync >= self._fsync_interval_s:
                last_sync = now
                try:
                    # Outside the lock: fsync may take long on a busy disk.
                    os.fsync(fileno)
                except OSError as exc:
                    with self._lock:
                        if not self._closed:
                            self._fail(exc)  # EIO at fsync: the data did not reach the disk
                    break
        self._notify_failure()

    def _check_file(self) -> None:
        """Raise when the ``.part`` was deleted (or its directory removed) under the recorder.

        Writes to an unlinked file succeed and vanish with it: only its path tells.
        """
        try:
            inode = os.stat(self.part_path).st_ino
        except FileNotFoundError:
            inode = -1
        if inode != self._inode:
            msg = "its file was deleted or its directory removed"
            raise FileNotFoundError(errno.ENOENT, msg, str(self.part_path))

    def flush(self) -> None:
        """Write the open chunk out now (the background thread does it every second)."""
        with self._lock:
            if self._closed or not self._dirty:
                return
            try:
                _flush(self._writer)
                self._dirty = False
            except Exception as exc:
                self._fail(exc)
        self._notify_failure()

    def _fail(self, exc: BaseException) -> None:
        """End the recording after a write error (called with the lock held).

        An I/O error (a full disk, EIO, the file gone) stops writing at once:
        what was flushed stays in the ``.part`` for salvage, and writing a
        summary onto a failing disk would only add a torn tail. Any other
        error (a bug encoding a message) still finishes the file.
        """
        self._error = exc
        if not isinstance(exc, OSError):
            try:
                self._finish_locked()
            except _FinishFailed as again:
                self._abandon(again.reason)
                return
            _log.error("recording to %s ended early: %s (the file is finished)", self.path, exc)
            return
        self._abandon(_reason(exc))

    def _abandon(self, reason: str) -> None:
        """Stop writing for good after an I/O error; the flushed ``.part`` stays (lock held)."""
        self._closed = True
        self._stop.set()
        _OPEN.discard(self)
        with contextlib.suppress(OSError, ValueError):
            self._file.close()  # its buffer may not fit on the disk either
        self._failure_reason = reason
        if self.part_path.exists():
            self._failure = f"{reason}; salvage with: groundstation salvage {self.part_path}"
        else:
            self._failure = f"{reason}; nothing was kept ({self.part_path} is gone)"
        _log.error("recording failed: %s", self._failure)
        self._failure_pending = True

    def _notify_failure(self) -> None:
        """Call ``on_failure`` once, outside the lock (it may ask for the state)."""
        with self._lock:
            if not self._failure_pending:
                return
            self._failure_pending = False
        if self._on_failure is not None:
            try:
                self._on_failure(self)
            except Exception:  # the listener's bug must not hide the failure
                _log.exception("on_failure callback failed")

    @property
    def closed(self) -> bool:
        """True once the recording is finished (or failed)."""
        return self._closed

    @property
    def error(self) -> BaseException | None:
        """The write error that ended the recording early, if any."""
        return self._error

    @property
    def failure(self) -> str | None:
        """One line when a write error ended the recording: why, and the salvage command.

        None while it records and after a clean finish. The ``.part``
        (``part_path``) then holds everything flushed before the error.
        """
        return self._failure

    @property
    def failure_reason(self) -> str | None:
        """Only the reason of ``failure`` (``No space left on device (ENOSPC)``)."""
        return self._failure_reason

    def close(self) -> Path:
        """Finish the file: overview attachment, summary, then rename to ``NAME.mcap``.

        Idempotent. Safe to call from any thread. A recording that failed
        (``failure``), or that cannot be finished now, is left as its
        ``.part`` for salvage, and that is the path returned.

        Returns
        -------
        Path
            The file on disk: ``NAME.mcap``, or ``NAME.mcap.part`` after a failure.

        """
        self._stop.set()
        if threading.current_thread() is not self._flusher:
            self._flusher.join(timeout=5.0)
        with self._lock:
            try:
                self._finish_locked()
            except _FinishFailed as exc:
                self._abandon(exc.reason)
        self._notify_failure()
        return self.path if self._failure is None else self.part_path

    def _finish_locked(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        _OPEN.discard(self)
        try:
            self._overview.sequence(self._seq_lost, self._seq_resyncs)
            overview = self._overview.build()
            # The last chunk first: the overview and metadata follow every message.
            _flush(self._writer)
            now = time.time_ns()
            self._writer.add_attachment(
                create_time=now,
                log_time=overview.t_end_ns or now,
                name=OVERVIEW_NAME,
                media_type=OVERVIEW_MEDIA_TYPE,
                data=msgspec.json.encode(overview),
            )
            end_info: dict[str, object] = {
                "firmware_version": self._firmware or "unknown",
                "param_hash": "unknown"
                if self._param_hash is None
                else f"0x{self._param_hash:08x}",
                "messages": self.message_count,
                "ended_utc": datetime.now(UTC).isoformat(timespec="seconds"),
                "ended_by": "error" if self._error is not None else "close",
            }
            self._writer.add_metadata(
                "session_end",
                {k: v if isinstance(v, str) else json.dumps(v) for k, v in end_info.items()},
            )
            _finish(self._writer)
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            os.replace(self.part_path, self.path)
            _fsync_dir(self.path.parent)
        except (OSError, ValueError) as exc:
            self._error = self._error or exc
            raise _FinishFailed(f"could not finish the file: {_reason(exc)}") from exc
        _log.info("recorded %d messages to %s", self.message_count, self.path)

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class _FinishFailed(Exception):
    """Finishing the file failed; ``reason`` says why in one line."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def _reason(exc: BaseException) -> str:
    """One line for a write error: the system's words and the errno name (``ENOSPC``)."""
    if isinstance(exc, OSError) and exc.errno is not None:
        name = errno.errorcode.get(exc.errno, str(exc.errno))
        return f"{exc.strerror or exc} ({name})"
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def _flush(writer: Writer) -> None:
    writer.flush()  # type: ignore[no-untyped-call]  # mcap 1.6 leaves it unannotated


def _finish(writer: Writer) -> None:
    writer.finish()  # type: ignore[no-untyped-call]


def _fsync_dir(folder: Path) -> None:
    # The rename is durable only once the directory entry is on disk.
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
