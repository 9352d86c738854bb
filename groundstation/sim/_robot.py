"""``SimulatedRobot``: one robot-sim process, its pty and its scenario socket."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import queue
import shutil
import socket
import subprocess
import tempfile
import threading
import time
import weakref
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, TYPE_CHECKING, Any, Literal, Self

from groundstation.errors import SimError
from groundstation.listener import SimTruth
from groundstation.sim._harness import ensure_firmware, ensure_harness

if TYPE_CHECKING:
    from groundstation.robot import Robot

__all__ = ["MotorModel", "SimConfig", "SimulatedRobot", "TruthSample"]

MotorModel = Literal["dc", "ideal_force"]
"""How the simulated wheels are driven: ``dc`` the wheeled robot on DC gear motors, an L298
and a battery; ``ideal_force`` the paper's cart pushed by exactly signed duty x ``u_max_n``."""

_log = logging.getLogger(__name__)

_RAD_TO_DEG = 57.29577951308232


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Options of one simulated robot (robot-sim's command line; see its ``--help``).

    Attributes
    ----------
    seed
        Noise seed: equal seeds give equal runs.
    tilt_deg
        Initial tilt, positive = leaning backward (toward -x).
    hold
        Hold the body at ``tilt_deg`` until the firmware drives the motors (it armed).
    speed
        Simulated seconds per wall second; 0 runs as fast as the CPU allows.
    duration_s
        Stop after this much simulated time (None: until closed).
    accel_density_ug, gyro_density_mdps
        White-noise densities, ug/sqrt(Hz) and mdeg/s/sqrt(Hz) (datasheet: 400, 5).
    gyro_bias_dps, bias_rw_dps
        Initial gyro bias on the pitch axis (chip Y) and its random walk (deg/s/sqrt(s)).
    vib_g
        Accelerometer vibration noise (std, g) at full motor duty.
    l_imu_m
        Height of the MPU6050 above the axle.
    friction_nspm
        Rolling friction b (N s/m), not given by the paper.
    u_max_n, enc_cpr, wheel_radius_m
        Force at full duty (``ideal_force`` only), encoder counts per wheel revolution,
        wheel radius.
    plant_hz
        RK4 step rate of the plant (>= 1000).
    motor_vnl_mps
        ``ideal_force`` only: a back-EMF, F = u_max (duty - v_rim / motor_vnl_mps);
        0 (default) applies the force exactly, as the paper's model does.
    accel_gravity_only
        Idealised accelerometer that senses gravity only (no cart or body acceleration):
        what the Kalman design assumes. For comparison runs; False is the real chip.
    motor_model
        ``dc`` (default): the wheeled robot (motors in the body) on two DC gear motors, an
        L298 and a battery, with the parameters below: a robot that could exist.
        ``ideal_force``: the paper's cart-pendulum pushed by the force signed duty x
        ``u_max_n``, no wheel or rotor inertia, no reaction on the body, for comparisons
        with the paper; the firmware must then drive it linearly (``drive_mode = 0``).
    mass_body_kg, com_height_m, body_inertia_kg_m2
        The body (pendulum): mass m, axle to its centre of mass l, pitch inertia I about
        that centre (both models).
    mass_base_kg
        The base (wheels, motors, axle): mass M (both models).
    wheel_inertia_kg_m2, rotor_inertia_kg_m2, gear_ratio, gear_eff
        ``dc``: both wheels about the axle J_w, one motor's rotor J_r, motor turns per wheel
        turn G, gearbox efficiency eta.
    motor_r_ohm, motor_kt_nm_per_a
        ``dc``: armature resistance R_a and torque constant k_t (= back-EMF constant, V s/rad).
    motor_coulomb_nm, motor_viscous_nms
        ``dc``: Coulomb friction (it sticks) and viscous friction (N m s/rad) at the motor shaft.
    drop_v, drop_v_per_a
        ``dc``: the L298's voltage drop up to 1 A and its growth above (V/A).
    batt_v, batt_r_ohm
        Battery open-circuit voltage and (``dc``) internal resistance: the terminal voltage
        sags with the current.
    batt_divider
        V_batt / V_pin of the divider into ADC1 (PC1; AVcc = 5 V); 0: none wired (the pin
        reads 0).
    motor_left_reversed, motor_right_reversed
        Miswiring: that motor's leads are swapped, so its wheel turns backward when the pins
        say forward. The firmware is not told (it finds out as on hardware).
    encoder_left_reversed, encoder_right_reversed
        Miswiring: that encoder's A and B are swapped, so it counts down rolling forward.
    imu_mount
        Miswiring: how the chip really sits on the body, a name of
        :mod:`protocol.imu_mount` (``"standard"``: as the firmware assumes; ``"x_backward"``:
        turned 180 deg about its Z; ``"upside_down"``: 180 deg about its X).

    Defaults are ``groundstation/robots/paper.toml``'s values, wired right; :meth:`from_robot`
    takes them from a robot file (the miswiring from its ``[sim.miswire]``).

    """

    seed: int = 1
    tilt_deg: float = 5.0
    hold: bool = True
    speed: float = 1.0
    duration_s: float | None = None
    accel_density_ug: float = 400.0
    gyro_density_mdps: float = 5.0
    gyro_bias_dps: float = 1.5
    bias_rw_dps: float = 0.005
    vib_g: float = 0.0
    l_imu_m: float = 0.08
    friction_nspm: float = 0.1
    u_max_n: float = 10.0
    enc_cpr: int = 1496
    wheel_radius_m: float = 0.0325
    plant_hz: float = 1000.0
    motor_vnl_mps: float = 0.0
    accel_gravity_only: bool = False
    motor_model: MotorModel = "dc"
    mass_body_kg: float = 0.285
    mass_base_kg: float = 0.285
    com_height_m: float = 0.0565
    body_inertia_kg_m2: float = 0.003639165
    wheel_inertia_kg_m2: float = 3.2e-5
    rotor_inertia_kg_m2: float = 5.0e-7
    gear_ratio: float = 34.0
    gear_eff: float = 0.75
    motor_r_ohm: float = 4.0
    motor_kt_nm_per_a: float = 0.0107
    motor_coulomb_nm: float = 0.0018
    motor_viscous_nms: float = 3.1e-7
    drop_v: float = 1.8
    drop_v_per_a: float = 1.4
    batt_v: float = 11.1
    batt_r_ohm: float = 0.15
    batt_divider: float = 4.0
    motor_left_reversed: bool = False
    motor_right_reversed: bool = False
    encoder_left_reversed: bool = False
    encoder_right_reversed: bool = False
    imu_mount: str = "standard"

    @classmethod
    def from_robot(cls, robot: Robot, **overrides: Any) -> SimConfig:
        """The simulated ``robot`` (a loaded robot file); ``overrides`` replace any field.

        The motor model stays this class's default (``dc``) unless overridden
        (``motor_model="ideal_force"``): the file describes the robot, not how to simulate it.

        Raises
        ------
        TypeError
            An override names no field of SimConfig.

        """
        unknown = sorted(set(overrides) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise TypeError(f"SimConfig has no field {', '.join(unknown)}")
        b, base, mot, drv = robot.body, robot.base, robot.motor, robot.driver
        miswire = robot.sim.miswire
        fields: dict[str, Any] = {
            "l_imu_m": b.imu_height_m,
            "mass_body_kg": b.mass_kg,
            "com_height_m": b.com_height_m,
            "body_inertia_kg_m2": b.inertia_kg_m2,
            "mass_base_kg": base.mass_kg,
            "wheel_radius_m": base.wheel_radius_m,
            "friction_nspm": base.friction_n_s_per_m,
            "wheel_inertia_kg_m2": base.wheel_inertia_kg_m2,
            "gear_ratio": mot.gear_ratio,
            "rotor_inertia_kg_m2": mot.rotor_inertia_kg_m2,
            "motor_r_ohm": mot.resistance_ohm,
            "motor_kt_nm_per_a": mot.torque_constant_n_m_per_a,
            "gear_eff": mot.gear_efficiency,
            "motor_coulomb_nm": mot.coulomb_friction_n_m,
            "motor_viscous_nms": mot.viscous_friction_n_m_s_per_rad,
            "drop_v": drv.drop_v,
            "drop_v_per_a": drv.drop_v_per_a,
            "batt_v": robot.battery.voltage_v,
            "batt_r_ohm": robot.battery.internal_resistance_ohm,
            "batt_divider": robot.battery.divider_ratio,
            "enc_cpr": robot.encoder.counts_per_rev,
            "accel_density_ug": robot.imu.accel_noise_ug_per_rt_hz,
            "gyro_density_mdps": robot.imu.gyro_noise_mdps_per_rt_hz,
            "u_max_n": robot.control.u_max_n,
            "motor_left_reversed": miswire.motor_left_reversed,
            "motor_right_reversed": miswire.motor_right_reversed,
            "encoder_left_reversed": miswire.encoder_left_reversed,
            "encoder_right_reversed": miswire.encoder_right_reversed,
            "imu_mount": miswire.imu_mount,
        }
        fields.update(overrides)
        return cls(**fields)

    def args(self) -> list[str]:
        """The robot-sim options for this configuration."""
        out = [
            f"--seed={self.seed}",
            f"--tilt={self.tilt_deg}",
            f"--speed={self.speed}",
            f"--accel-density={self.accel_density_ug}",
            f"--gyro-density={self.gyro_density_mdps}",
            f"--gyro-bias={self.gyro_bias_dps}",
            f"--bias-rw={self.bias_rw_dps}",
            f"--vib={self.vib_g}",
            f"--l-imu={self.l_imu_m}",
            f"--friction={self.friction_nspm}",
            f"--u-max={self.u_max_n}",
            f"--enc-cpr={self.enc_cpr}",
            f"--wheel-radius={self.wheel_radius_m}",
            f"--plant-hz={self.plant_hz}",
            f"--motor-vnl={self.motor_vnl_mps}",
            f"--motor-model={self.motor_model}",
            f"--mass-body={self.mass_body_kg!r}",
            f"--mass-base={self.mass_base_kg!r}",
            f"--com-height={self.com_height_m!r}",
            f"--body-inertia={self.body_inertia_kg_m2!r}",
            f"--wheel-inertia={self.wheel_inertia_kg_m2!r}",
            f"--rotor-inertia={self.rotor_inertia_kg_m2!r}",
            f"--gear-ratio={self.gear_ratio!r}",
            f"--gear-eff={self.gear_eff!r}",
            f"--motor-r={self.motor_r_ohm!r}",
            f"--motor-kt={self.motor_kt_nm_per_a!r}",
            f"--motor-coulomb={self.motor_coulomb_nm!r}",
            f"--motor-viscous={self.motor_viscous_nms!r}",
            f"--drop-v={self.drop_v!r}",
            f"--drop-v-per-a={self.drop_v_per_a!r}",
            f"--batt-v={self.batt_v!r}",
            f"--batt-r={self.batt_r_ohm!r}",
            f"--batt-divider={self.batt_divider!r}",
            f"--imu-mount={self.imu_mount}",
        ]
        flags = {
            "--motor-left-reversed": self.motor_left_reversed,
            "--motor-right-reversed": self.motor_right_reversed,
            "--encoder-left-reversed": self.encoder_left_reversed,
            "--encoder-right-reversed": self.encoder_right_reversed,
        }
        out += [flag for flag, on in flags.items() if on]
        if not self.hold:
            out.append("--no-hold")
        if self.accel_gravity_only:
            out.append("--accel-gravity-only")
        if self.duration_s is not None:
            out.append(f"--duration={self.duration_s}")
        return out


@dataclass(frozen=True, slots=True)
class TruthSample:
    """One record of the harness's truth stream (SI units, phi positive backward).

    ``u_n`` is the force on the cart (``ideal_force``) or the force-equivalent of the
    motors' torque at the wheels, eta G k_t (i_left + i_right) / r (``dc``: zero when no
    current flows); ``u_delivered_n`` is what acts on the plant, the Coulomb and viscous
    friction included (wheel torque / r; equal to ``u_n`` for ``ideal_force``). Duties are
    signed (-1..1, 0 when coasting or braking), currents positive forward, ``v_batt_v``
    the battery's terminal voltage; ``lifted`` and ``guided`` say where a hand holds the body
    (in the air; at its pitch on the floor).
    """

    t_sim_s: float
    phi_rad: float
    phi_dot_rps: float
    x_m: float
    x_dot_mps: float
    x_ddot_mps2: float
    u_n: float
    acc_angle_deg: float
    held: bool
    fallen: bool
    duty_left: float = 0.0
    duty_right: float = 0.0
    i_left_a: float = 0.0
    i_right_a: float = 0.0
    v_batt_v: float = 0.0
    u_delivered_n: float = 0.0
    lifted: bool = False
    guided: bool = False

    @classmethod
    def from_record(cls, r: dict[str, Any]) -> TruthSample:
        """Build from one decoded ``{"type": "truth", ...}`` line."""
        return cls(
            t_sim_s=float(r["t"]),
            phi_rad=float(r["phi"]),
            phi_dot_rps=float(r["phi_dot"]),
            x_m=float(r["x"]),
            x_dot_mps=float(r["x_dot"]),
            x_ddot_mps2=float(r["x_ddot"]),
            u_n=float(r["u"]),
            acc_angle_deg=float(r["acc_deg"]),
            held=bool(r["held"]),
            fallen=bool(r["fallen"]),
            duty_left=float(r["duty_left"]),
            duty_right=float(r["duty_right"]),
            i_left_a=float(r["i_left"]),
            i_right_a=float(r["i_right"]),
            v_batt_v=float(r["v_batt"]),
            u_delivered_n=float(r["u_delivered"]),
            lifted=bool(r["lifted"]),
            guided=bool(r["guided"]),
        )

    def to_sim_truth(self) -> SimTruth:
        """The station's ``SimTruth`` (degrees) for ``/sim/truth``."""
        return SimTruth(
            t_sim_s=self.t_sim_s,
            phi_deg=self.phi_rad * _RAD_TO_DEG,
            phi_dot_dps=self.phi_dot_rps * _RAD_TO_DEG,
            x_m=self.x_m,
            x_dot_mps=self.x_dot_mps,
            duty_left=self.duty_left,
            duty_right=self.duty_right,
            i_left_a=self.i_left_a,
            i_right_a=self.i_right_a,
            v_batt_v=self.v_batt_v,
            u_delivered_n=self.u_delivered_n,
        )


_CLOSED = object()


class SimulatedRobot:
    """The real firmware ELF running in the simulated robot, on a pty.

    Use as a context manager; ``close()`` always stops the process (also on
    errors and Ctrl-C) and never hangs.

    Parameters
    ----------
    elf
        Firmware ELF; default ``firmware/build/robot.elf`` (built if missing).
    config
        Harness options; ``seed``, ``tilt_deg``, ``fast`` and ``speed`` override it.
    fast
        Run as fast as possible (``speed = 0``) instead of in real time.
    build
        Build the harness (and the default firmware) when missing or stale.
    start_timeout_s
        How long to wait for the harness to report ready.

    Examples
    --------
    >>> with SimulatedRobot(seed=3) as robot:  # doctest: +SKIP
    ...     port = serial.Serial(robot.port, 1_000_000, timeout=0.1)
    ...     robot.push(1.0)

    """

    def __init__(
        self,
        elf: str | Path | None = None,
        *,
        config: SimConfig | None = None,
        seed: int | None = None,
        tilt_deg: float | None = None,
        fast: bool = False,
        speed: float | None = None,
        build: bool = True,
        start_timeout_s: float = 15.0,
    ) -> None:
        cfg = config or SimConfig()
        changes: dict[str, Any] = {}
        if seed is not None:
            changes["seed"] = seed
        if tilt_deg is not None:
            changes["tilt_deg"] = tilt_deg
        if fast:
            changes["speed"] = 0.0
        if speed is not None:
            changes["speed"] = speed
        self.config = dataclasses.replace(cfg, **changes)
        harness = ensure_harness(build=build)
        self.elf = ensure_firmware(Path(elf) if elf is not None else None, build=build)

        self._dir = Path(tempfile.mkdtemp(prefix="robot-sim-"))
        self._link = self._dir / "ttySIM0"
        self._sock_path = self._dir / "control.sock"
        self._log_path = self._dir / "robot-sim.log"
        self._lock = threading.Lock()
        self._replies: queue.Queue[dict[str, Any]] = queue.Queue()
        self._truth: queue.Queue[Any] = queue.Queue(maxsize=200_000)
        self._events: queue.Queue[dict[str, Any]] = queue.Queue()
        self._stdout_lines: queue.Queue[Any] = queue.Queue()
        self._callbacks: list[Callable[[SimTruth], None]] = []
        self._queue_truth = False  # only once someone iterates: callbacks need no queue
        self._closed = False
        self._sock: socket.socket | None = None
        self.ready: dict[str, Any] = {}
        self.exit_record: dict[str, Any] | None = None
        self.selftest_record: dict[str, Any] | None = None

        cmd = [
            str(harness),
            *self.config.args(),
            f"--pty-link={self._link}",
            f"--control={self._sock_path}",
            str(self.elf),
        ]
        _log.info("starting %s", " ".join(cmd))
        self._stderr = self._log_path.open("wb")
        try:
            self._proc = subprocess.Popen(
                cmd,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=self._stderr,
                start_new_session=True,
            )
        except OSError as exc:
            self._stderr.close()
            shutil.rmtree(self._dir, ignore_errors=True)
            raise SimError(f"cannot start the simulator {harness}: {exc}") from exc
        self._finalizer = weakref.finalize(self, _kill, self._proc)
        assert self._proc.stdout is not None
        self._stdout_thread = threading.Thread(
            target=self._read_stdout,
            args=(self._proc.stdout,),
            name="robot-sim-stdout",
            daemon=True,
        )
        self._stdout_thread.start()
        self._reader: threading.Thread | None = None
        try:
            self._wait_ready(start_timeout_s)
            self._connect()
        except BaseException:
            self.close()
            raise

    # ----------------------------------------------------------------- start-up
    def _read_stdout(self, stream: IO[bytes]) -> None:
        for raw in stream:
            try:
                record = json.loads(raw)
            except ValueError:
                continue
            kind = record.get("type")
            if kind == "exit":
                self.exit_record = record
            elif kind == "selftest":
                self.selftest_record = record
            self._stdout_lines.put(record)
        self._stdout_lines.put(_CLOSED)

    def _last_log_line(self) -> str:
        with contextlib.suppress(OSError):
            lines = self._log_path.read_text(errors="replace").strip().splitlines()
            if lines:
                return lines[-1]
        return "no message"

    def _wait_ready(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise SimError(f"the simulator did not start within {timeout_s:g} s")
            try:
                record = self._stdout_lines.get(timeout=left)
            except queue.Empty:
                continue
            if record is _CLOSED:
                self._proc.wait(timeout=5)
                raise SimError(
                    f"the simulator exited at start-up ({self._proc.returncode}): "
                    f"{self._last_log_line()}"
                )
            if record.get("type") == "ready":
                self.ready = record
                return

    def _connect(self) -> None:
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.settimeout(5.0)
        try:
            sock.connect(str(self._sock_path))
        except OSError as exc:
            sock.close()
            raise SimError(f"cannot connect to the simulator's socket: {exc}") from exc
        sock.settimeout(None)
        self._sock = sock
        self._reader = threading.Thread(
            target=self._read_socket, args=(sock,), name="robot-sim-control", daemon=True
        )
        self._reader.start()

    def _read_socket(self, sock: socket.socket) -> None:
        buf = b""
        while True:
            try:
                chunk = sock.recv(65536)
            except OSError:
                break
            if not chunk:
                break
            buf += chunk
            *lines, buf = buf.split(b"\n")
            for line in lines:
                self._dispatch(line)
        self._replies.put({"type": "error", "msg": "the simulator closed its socket"})
        self._put_truth(_CLOSED)

    def _dispatch(self, line: bytes) -> None:
        try:
            record = json.loads(line)
        except ValueError:
            return
        kind = record.get("type")
        if kind == "truth":
            sample = TruthSample.from_record(record)
            if self._queue_truth:
                self._put_truth(sample)
            if self._callbacks:
                truth = sample.to_sim_truth()
                for cb in list(self._callbacks):
                    cb(truth)
        elif kind == "event":
            self._events.put(record)
        else:
            self._replies.put(record)

    def _put_truth(self, item: Any) -> None:
        while True:
            try:
                self._truth.put_nowait(item)
                return
            except queue.Full:
                with contextlib.suppress(queue.Empty):
                    self._truth.get_nowait()  # keep the newest

    # ----------------------------------------------------------------- requests
    def request(self, line: str, *, timeout_s: float = 10.0) -> dict[str, Any]:
        """Send one scenario request (``firmware/sim/README.md``) and return the answer.

        Raises
        ------
        SimError
            The harness answered with an error, did not answer, or is gone.

        """
        if self._closed or self._sock is None:
            raise SimError("the simulated robot is closed")
        with self._lock:
            try:
                self._sock.sendall(line.encode() + b"\n")
            except OSError as exc:
                raise SimError(f"the simulator is gone: {exc}") from exc
            try:
                reply = self._replies.get(timeout=timeout_s)
            except queue.Empty:
                raise SimError(
                    f"the simulator did not answer {line.split(maxsplit=1)[0]!r}"
                ) from None
        if reply.get("type") == "error":
            raise SimError(f"simulator: {reply.get('msg', 'error')} ({line})")
        return reply

    @property
    def port(self) -> str:
        """The serial port path (a stable symlink to the pty) to open with pyserial."""
        return str(self._link)

    @property
    def pty_path(self) -> str:
        """The pty slave itself (``/dev/pts/N``)."""
        return str(self.ready.get("pty", ""))

    @property
    def pid(self) -> int:
        """Process id of the harness (for CPU measurements, e.g. ``/proc/PID/stat``)."""
        return self._proc.pid

    def push(self, impulse_rad_s: float) -> float:
        """Change phi_dot at once by ``impulse_rad_s``; returns the new phi_dot (rad/s)."""
        return float(self.request(f"push {impulse_rad_s!r}")["phi_dot"])

    def reset(self) -> None:
        """Put the robot back at the set tilt, x = 0, held until the firmware drives."""
        self.request("reset")

    def set_tilt(self, tilt_deg: float) -> None:
        """Place the body at ``tilt_deg`` (phi_dot = 0); also the tilt of later resets."""
        self.request(f"tilt {tilt_deg!r}")

    def hold(self, tilt_deg: float | None = None, *, over_s: float | None = None) -> None:
        """Hold the body (at ``tilt_deg`` or the set tilt) until the firmware drives.

        With ``over_s`` the hand takes the body where it is and turns it to ``tilt_deg`` in
        that many simulated seconds (a smooth half-cosine: the gyro and the accelerometer
        feel the turn, as when tilting a robot by hand), then holds it there.

        Raises
        ------
        SimError
            ``over_s`` without ``tilt_deg``, or not in (0, 60] s; or the harness is gone.

        """
        if over_s is not None:
            if tilt_deg is None:
                raise SimError("hold(over_s=...) needs the tilt to turn to")
            self.request(f"hold {tilt_deg!r} {over_s!r}")
            return
        self.request("hold" if tilt_deg is None else f"hold {tilt_deg!r}")

    def release(self) -> None:
        """Let go of the body now."""
        self.request("release")

    def lift(self, tilt_deg: float | None = None, *, over_s: float | None = None) -> None:
        """Hold the body in the air (at ``tilt_deg`` or where it is), the wheels free.

        The motors then spin the wheels against their own friction and inertia only (a
        robot on a stand); ``release()`` or ``reset()`` puts it down, the wheels stopped.
        Tilting the lifted body turns its wheels with it (the gearboxes hold them), so the
        encoders do not count a tilt. With ``over_s`` the body is lifted where it is and
        turned to ``tilt_deg`` smoothly in that many simulated seconds, as :meth:`hold`
        does. Only with ``motor_model="dc"``.

        Raises
        ------
        SimError
            The simulator runs the ideal force source (it has no wheels), ``over_s`` without
            ``tilt_deg`` or not in (0, 60] s, or the harness is gone.

        """
        if over_s is not None:
            if tilt_deg is None:
                raise SimError("lift(over_s=...) needs the tilt to turn to")
            self.request(f"lift {tilt_deg!r} {over_s!r}")
            return
        self.request("lift" if tilt_deg is None else f"lift {tilt_deg!r}")

    def guide(self, tilt_deg: float | None = None) -> None:
        """Hold the body's pitch by hand (at ``tilt_deg`` or where it is), the wheels on the floor.

        A driven wheel then rolls the robot along, x'' = tau / r - b x' over the whole
        mass (the hand takes the reaction on the body): the accelerometer feels the roll
        and the encoders count it, so the drive's direction can be told from an encoder's.
        The motors do not release it; ``release()``, ``hold()``, ``lift()`` or ``reset()``
        end it. Only with ``motor_model="dc"``.

        Raises
        ------
        SimError
            The simulator runs the ideal force source (it has no wheels), or is gone.

        """
        self.request("guide" if tilt_deg is None else f"guide {tilt_deg!r}")

    def set_noise(self, accel_density_ug: float, gyro_density_mdps: float) -> None:
        """Change the white-noise densities (ug/sqrt(Hz), mdeg/s/sqrt(Hz))."""
        self.request(f"noise {accel_density_ug!r} {gyro_density_mdps!r}")

    def set_imu_connected(self, connected: bool) -> None:
        """Unplug (False) or plug back (True) the MPU6050: it stops answering on TWI."""
        self.request("imu on" if connected else "imu off")

    def set_encoders(self, enabled: bool, wheel: Literal["both", "left", "right"] = "both") -> None:
        """Kill (False) or revive (True) the wheel encoders, both or one (``wheel``).

        A dead encoder emits no edges, so the firmware's count stops; revived, it
        counts on from where it stopped (the motion it missed is not replayed).

        Raises
        ------
        SimError
            ``wheel`` is not ``both``, ``left`` or ``right``, or the harness is gone.

        """
        if wheel not in ("both", "left", "right"):
            raise SimError(f"wheel must be both, left or right, not {wheel!r}")
        self.request(f"encoders {'on' if enabled else 'off'} {wheel}")

    def status(self) -> dict[str, Any]:
        """Harness statistics: time, pty bytes, stalls, real-time factor, CPU share."""
        return self.request("status")

    def twi_report(self) -> dict[str, Any]:
        """The last 14-byte TWI burst the firmware made: status codes, cycles, us."""
        return self.request("twi")

    def wait_event(self, name: str, *, timeout_s: float = 10.0) -> dict[str, Any]:
        """Wait for a harness event (``released``, ``fallen``); returns its record.

        Raises
        ------
        SimError
            It did not happen within ``timeout_s`` wall seconds.

        """
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                record = self._events.get(timeout=left)
            except queue.Empty:
                break
            if record.get("event") == name:
                return record
        raise SimError(f"no {name!r} from the simulator within {timeout_s:g} s")

    def stream_truth(self, rate_hz: float = 100.0) -> None:
        """Start (rate > 0) or stop (0) the truth stream at ``rate_hz`` simulated."""
        self.request(f"truth {rate_hz!r}")

    def truth_samples(
        self, rate_hz: float = 100.0, *, timeout_s: float | None = None
    ) -> Iterator[TruthSample]:
        """Yield full truth records until closed (or ``timeout_s`` without one)."""
        self._queue_truth = True
        self.stream_truth(rate_hz)
        while True:
            try:
                item = self._truth.get(timeout=timeout_s)
            except queue.Empty:
                return
            if item is _CLOSED:
                return
            yield item

    def truth(
        self, rate_hz: float = 100.0, *, timeout_s: float | None = None
    ) -> Iterator[SimTruth]:
        """Yield the true state as ``SimTruth`` (for ``/sim/truth``) until closed."""
        for sample in self.truth_samples(rate_hz, timeout_s=timeout_s):
            yield sample.to_sim_truth()

    def on_truth(self, callback: Callable[[SimTruth], None], rate_hz: float = 100.0) -> None:
        """Call ``callback`` from the reader thread for every truth record."""
        self._callbacks.append(callback)
        self.stream_truth(rate_hz)

    # ----------------------------------------------------------------- shutdown
    @property
    def running(self) -> bool:
        """True while the harness process runs."""
        return self._proc.poll() is None

    def close(self) -> None:
        """Stop the harness (SIGTERM, then SIGKILL) and clean up; never hangs."""
        if self._closed:
            return
        self._closed = True
        _kill(self._proc)
        if self._sock is not None:
            with contextlib.suppress(OSError):
                self._sock.shutdown(socket.SHUT_RDWR)
            self._sock.close()
        for thread in (self._reader, self._stdout_thread):
            if thread is not None:
                thread.join(timeout=2.0)
        if self._proc.stdout is not None:
            with contextlib.suppress(OSError):
                self._proc.stdout.close()
        self._stderr.close()
        self._finalizer.detach()
        shutil.rmtree(self._dir, ignore_errors=True)

    def log_text(self) -> str:
        """The harness's stderr so far (empty after close)."""
        with contextlib.suppress(OSError):
            return self._log_path.read_text(errors="replace")
        return ""

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def _kill(proc: subprocess.Popen[bytes]) -> None:
    """SIGTERM, wait up to 3 s, then SIGKILL: the harness checks its stop flag every 1 ms."""
    if proc.poll() is None:
        with contextlib.suppress(OSError):
            proc.terminate()
        try:
            proc.wait(timeout=3.0)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(OSError):
                proc.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=3.0)
