"""A pluggable "USB cable" between a robot's pty and the station, and a wire sniffer.

The simulated robot's pty cannot be unplugged without stopping the robot. This
relay sits between them: it opens the robot's pty and offers a fresh pty slave
behind a symlink (the "device"). ``unplug`` removes the symlink and closes the
master (the station's reads fail with EIO, as for a vanished USB adapter);
``replug`` makes a new pty and moves the symlink atomically (LINK-NOTES.md).
The robot keeps running meanwhile; what it sends while unplugged is dropped.
Every frame the station sends is decoded (``station_frames``) so a test can say
exactly what left the station; ``inject`` writes raw bytes to the robot.
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
import threading
import time
import tty
from pathlib import Path

from protocol.codec import Received, StreamDecoder


class PtyRelay:
    def __init__(self, robot_port: str, link_path: Path) -> None:
        self.link_path = link_path
        self._robot = os.open(robot_port, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self._robot)
        self._lock = threading.Lock()
        self._write_lock = threading.Lock()  # whole frames: injected and relayed never interleave
        self._master: int | None = None
        self._slave: int | None = None
        self._to_station = bytearray()
        self.dropped_while_unplugged = 0
        self.to_station_bytes = 0
        self._sniffer = StreamDecoder()
        self.station_frames: list[Received] = []
        self._robot_sniffer = StreamDecoder()
        #: (monotonic s, frame) of everything the robot sent, plugged or not.
        self.robot_frames: list[tuple[float, Received]] = []
        self._stop = threading.Event()
        self.plug()
        self._thread = threading.Thread(target=self._run, name="pty-relay", daemon=True)
        self._thread.start()

    # -- the cable ----------------------------------------------------------------------
    def plug(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        tmp = self.link_path.with_name(self.link_path.name + ".new")
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        os.symlink(os.ttyname(slave), tmp)
        with self._lock:
            self._master, self._slave = master, slave
            self._to_station.clear()
        os.replace(tmp, self.link_path)

    def unplug(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            self.link_path.unlink()
        with self._lock:
            fds = (self._master, self._slave)
            self._master = self._slave = None
            self._to_station.clear()
        for fd in fds:
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)

    def inject(self, data: bytes) -> None:
        """Raw bytes to the robot, as if the station had sent them."""
        with self._write_lock:
            view = memoryview(data)
            while view:
                try:
                    n = os.write(self._robot, view)
                except BlockingIOError:
                    select.select([], [self._robot], [], 0.05)
                    continue
                view = view[n:]

    def robot_sent_after(self, t: float, kind: type) -> list[tuple[float, Received]]:
        with self._lock:
            return [
                (ts, r) for ts, r in self.robot_frames if ts >= t and isinstance(r.message, kind)
            ]

    def sent_by_station(self, kind: type) -> list:
        with self._lock:
            return [r.message for r in self.station_frames if isinstance(r.message, kind)]

    # -- the copy loop ----------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                master = self._master
            fds = [self._robot] + ([master] if master is not None else [])
            wfds = [master] if master is not None and self._to_station else []
            try:
                readable, writable, _ = select.select(fds, wfds, [], 0.01)
            except (OSError, ValueError):
                continue  # the master was closed under us (unplug)
            if self._robot in readable:
                self._from_robot()
            if master is not None and master in readable:
                self._from_station(master)
            if master is not None and master in writable:
                self._flush(master)

    def _from_robot(self) -> None:
        try:
            data = os.read(self._robot, 65536)
        except BlockingIOError:
            return
        except OSError:
            self._stop.wait(0.01)
            return
        now = time.monotonic()
        frames = self._robot_sniffer.feed(data)
        with self._lock:
            self.robot_frames.extend((now, f) for f in frames)
            if self._master is None:
                self.dropped_while_unplugged += len(data)
                return
            self._to_station += data
            master = self._master
        self._flush(master)

    def _flush(self, master: int) -> None:
        with self._lock:
            if master != self._master or not self._to_station:
                return
            try:
                n = os.write(master, self._to_station)
            except OSError as exc:
                if exc.errno not in (errno.EAGAIN, errno.EIO):
                    raise
                return
            self.to_station_bytes += n
            del self._to_station[:n]

    def _from_station(self, master: int) -> None:
        try:
            data = os.read(master, 65536)
        except OSError:
            return  # EAGAIN, or EIO: no station has the slave open
        if not data:
            return
        frames = self._sniffer.feed(data)
        with self._lock:
            self.station_frames.extend(frames)
        self.inject(data)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.unplug()
        with contextlib.suppress(OSError):
            os.close(self._robot)
