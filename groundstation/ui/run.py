"""Putting the live station together: robot (real or simulated), session, recorder, UI.

:class:`LiveStation` owns everything it starts and stops all of it in
:meth:`LiveStation.close` (also on errors during start-up), in reverse
order: UI loop, recording, session, simulated robot, web server.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from groundstation.ui.app import AppOptions, LiveApp
from groundstation.ui.controller import Controller
from groundstation.ui.design_adapter import StationDesigner
from groundstation.ui.kalman import KalmanPreviewResult, run_preview
from groundstation.ui.live_model import LiveModel
from groundstation.ui.server import ServerAddress, start_server

if TYPE_CHECKING:
    import viser

    from groundstation.design.model import Dynamics
    from groundstation.robot import Robot
    from groundstation.session import Session
    from groundstation.sim.headless import MotorModel
    from groundstation.ui.recording import SessionRecording
    from groundstation.ui.setup_runner import SetupRunner
    from groundstation.ui.sim_supervisor import SimSupervisor

logger = logging.getLogger(__name__)

DEFAULT_RECORD_DIR = Path("recordings")


@dataclass(frozen=True, slots=True)
class StationOptions:
    """What ``groundstation ui`` was asked for."""

    serial: str | None = None  # None: the simulated robot
    host: str = "127.0.0.1"
    http_port: int = 8080
    allow_remote: bool = False
    token: str | None = None  # with allow_remote: every client must bring it
    remote_names: tuple[str, ...] = ()  # Host names remote browsers use for this machine
    read_only: bool = False
    record_dir: Path | None = None  # record every session into it from the start
    recordings_dir: Path = DEFAULT_RECORD_DIR  # where Start recording writes without record_dir
    sim_seed: int = 1
    truth_rate_hz: float = 100.0
    robot: Robot | None = None  # the robot file (None: the default, the paper's robot)
    motor_model: MotorModel = "dc"  # how the simulator drives the wheels


class LiveStation:
    """The running station; use as a context manager."""

    def __init__(self, options: StationOptions) -> None:
        self.options = options
        self.sim: SimSupervisor | None = None  # restarts a simulator that died
        self.session: Session | None = None
        self.recording: SessionRecording | None = None
        self.server: viser.ViserServer | None = None
        self.app: LiveApp | None = None
        self.robot: Robot | None = None  # the robot file this station serves
        self.address: ServerAddress | None = None
        self.setup: SetupRunner | None = None  # bring-up's steps, one at a time per station
        self.model = LiveModel()
        self.controller: Controller | None = None
        try:
            self._start()
        except BaseException:
            self.close()
            raise

    def _start(self) -> None:
        from groundstation.robot import load_robot
        from groundstation.robot.geometry import RobotGeometry
        from groundstation.session import Session, SessionOptions
        from groundstation.ui.recording import SessionRecording

        o = self.options
        robot = o.robot if o.robot is not None else load_robot()
        self.robot = robot
        # The port first: a busy port must fail before a simulator starts.
        self.server, self.address = start_server(
            o.host,
            o.http_port,
            allow_remote=o.allow_remote,
            token=o.token,
            remote_names=o.remote_names,
        )
        if o.serial is None:
            from groundstation.sim import SimConfig, SimulatedRobot
            from groundstation.ui.sim_supervisor import SimNotice, SimSupervisor

            def sim_notice(notice: SimNotice) -> None:  # into the log panel and the recording
                if self.session is not None:
                    self.session.emit(notice.level, "sim", "sim_restart", notice.text)

            config = SimConfig.from_robot(robot, motor_model=o.motor_model, seed=o.sim_seed)
            self.sim = SimSupervisor(lambda: SimulatedRobot(config=config), notify=sim_notice)
            port = self.sim.port
        else:
            port = o.serial
        from groundstation.design.robot_design import robot_models

        simulated = self.sim is not None
        dynamics: Dynamics = "cart" if simulated and o.motor_model == "ideal_force" else "wheeled"
        # Gains are checked on this robot's models; the simulated robot is this station's
        # own: after a restart it gets its set again.
        self.session = Session(
            port,
            options=SessionOptions(
                auto_reapply=simulated, robot_models=robot_models(robot, dynamics)
            ),
        )
        self.session.add_listener(self.model)
        designer = StationDesigner.for_robot(robot, dynamics)
        self.controller = Controller(self.session, designer, sim=self.sim)
        self.session.add_listener(self.controller)
        if not simulated:
            from groundstation.ui.robot_file_check import RobotFileCheck

            self.session.add_listener(RobotFileCheck(self.session, robot))
        self.session.start()
        from groundstation.ui.setup_runner import SetupRunner

        sim_supervisor = self.sim
        self.setup = SetupRunner(
            self.session,
            sim_robot=(lambda: sim_supervisor.robot) if sim_supervisor is not None else None,
            robot_path=o.robot.path if o.robot is not None else None,
        )
        if self.sim is not None:
            session = self.session
            self.sim.on_truth(lambda t: session.feed_truth(time.time_ns(), t), o.truth_rate_hz)
            self._apply_robot_file(robot, o.motor_model)
        self.recording = SessionRecording(
            self.session,
            o.record_dir or o.recordings_dir,
            metadata=self._recording_metadata(robot),
            geometry=RobotGeometry.from_robot(robot),
        )
        if o.record_dir is not None:
            self.recording.start()
        model = self.model

        def kalman(
            q_angle: float, q_bias: float, r_measure: float, seconds: float
        ) -> KalmanPreviewResult:
            return run_preview(model, q_angle, q_bias, r_measure, seconds)

        self.app = LiveApp(
            self.server,
            self.model,
            None if o.read_only else self.controller,
            options=AppOptions(
                read_only=o.read_only,
                sim=self.sim is not None,
                geometry=RobotGeometry.from_robot(robot),
            ),
            designer=designer,
            recorder=self.recording,
            kalman_preview=kalman,
            last_file=self.recording.last_file,
            sim_notice=(lambda: sim.notice) if (sim := self.sim) is not None else None,
            setup=None if o.read_only else self.setup,
            emit=self.session.emit,  # the page's warnings reach the log and the recording too
        )
        self.app.start()

    def _apply_robot_file(self, robot: Robot, motor_model: MotorModel) -> None:
        """Send the simulated robot its file's drive and the gains its weights design.

        Sent without waiting: the robot answers once it has booted, before anyone can
        arm it from the page; the Tune tab then shows the set as applied.
        """
        from groundstation.robot.firmware_params import params_for_robot
        from groundstation.sim.headless import design_for_sim

        assert self.session is not None
        design = design_for_sim(robot, motor_model)
        self.session.submit_params(params_for_robot(robot, design, drive=motor_model))
        gains = ", ".join(f"{k} {v:.4g}" for k, v in zip(design.gain_fields, design.K, strict=True))
        self.session.emit(
            "info", "station", "robot_file", f"robot file {robot.name}: sent its gains ({gains})"
        )

    def _recording_metadata(self, robot: Robot) -> dict[str, dict[str, str]]:
        meta = {"robot": {"name": robot.name, "toml": robot.toml_text}}
        if self.sim is not None:
            meta["sim"] = {
                "motor_model": self.options.motor_model,
                "seed": str(self.options.sim_seed),
            }
        return meta

    def close(self) -> None:
        """Stop everything this station started (idempotent, never raises)."""
        steps = (
            ("bring-up", self.setup.close if self.setup else None),
            ("UI loop", self.app.stop if self.app else None),
            ("recording", self.recording.stop if self.recording else None),
            ("session", self.session.close if self.session else None),
            ("simulated robot", self.sim.close if self.sim else None),
            ("web server", self.server.stop if self.server else None),
        )
        for name, step in steps:
            if step is None:
                continue
            try:
                step()
            except Exception:
                logger.exception("stopping the %s failed", name)
        self.setup = None
        self.app = None
        self.recording = None
        self.session = None
        self.sim = None
        self.server = None

    def __enter__(self) -> LiveStation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def wait(self, duration_s: float | None = None) -> None:
        """Block until Ctrl-C (KeyboardInterrupt propagates) or ``duration_s``."""
        done = threading.Event()
        done.wait(duration_s) if duration_s is not None else _forever(done)


def _forever(event: threading.Event) -> None:
    while not event.wait(1.0):
        pass


def run_ui_command(
    *,
    serial: str | None,
    sim: bool,
    host: str,
    http_port: int,
    allow_remote: bool,
    read_only: bool,
    record_dir: Path | None,
    duration_s: float | None = None,
    token_file: Path | None = None,
    remote_names: tuple[str, ...] = (),
    robot: Robot | None = None,
    motor_model: MotorModel = "dc",
) -> None:
    """``groundstation ui``: serve the live UI until Ctrl-C (or ``duration_s``).

    With ``allow_remote`` every client needs a token: read from ``token_file``,
    else from the environment (``GROUNDSTATION_TOKEN``), else a new random one;
    the printed URL carries it.

    Raises
    ------
    GroundstationError
        One line: both ``--serial`` and ``--sim``, a busy port, a refused host, no robot,
        an unusable token.

    """
    import os
    import signal

    from groundstation.ui.guard import TokenError, load_token
    from groundstation.ui.server import UiError
    from groundstation.ui.ui_options import ui_option_problem

    if serial is not None and sim:
        msg = "choose one of --serial PORT and --sim"
        raise UiError(msg)
    problem = ui_option_problem(
        serial=serial,
        http_port=http_port,
        allow_remote=allow_remote,
        token_file=token_file,
        remote_names=remote_names,
    )
    if problem is not None:
        raise UiError(problem.reason)
    token: str | None = None
    if allow_remote:
        try:
            token, _source = load_token(token_file, dict(os.environ))
        except TokenError as exc:
            raise UiError(str(exc)) from None
    options = StationOptions(
        serial=serial,
        host=host,
        http_port=http_port,
        allow_remote=allow_remote,
        token=token,
        remote_names=remote_names,
        read_only=read_only,
        record_dir=record_dir,
        robot=robot,
        motor_model=motor_model,
    )

    def _terminate(signum: int, frame: object) -> None:
        # SIGTERM stops like Ctrl-C: the simulator and the recording are closed.
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        _serve(options, read_only=read_only, record_dir=record_dir, duration_s=duration_s)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _serve(
    options: StationOptions, *, read_only: bool, record_dir: Path | None, duration_s: float | None
) -> None:
    import sys

    serial = options.serial
    with LiveStation(options) as station:
        assert station.address is not None
        robot = "simulated robot" if serial is None else serial
        mode = ", read-only" if read_only else ""
        sys.stderr.write(f"groundstation: {robot} live on {station.address.url}{mode}\n")
        if options.allow_remote:
            sys.stderr.write(
                "groundstation: warning: the UI is reachable from other machines; its only "
                "authentication is the token in that URL (every client needs it)\n"
            )
        if station.recording is not None and record_dir is not None:
            sys.stderr.write(f"groundstation: recording into {record_dir}\n")
        try:
            station.wait(duration_s)
        except KeyboardInterrupt:
            sys.stderr.write("groundstation: stopping\n")
