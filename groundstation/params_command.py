"""``groundstation params save|load|diff FILE``: a robot's parameter set and a TOML file.

The robot is a real one (``--serial PORT``) or the simulated one (``--sim``,
running its robot file's set as ``groundstation ui --sim`` does). The set the
robot runs (RAM) is what it answers to PARAM_GET; ``load`` sends the file's
set over it through the session's checks (bounds, a stabilising gain) and
writes EEPROM only with ``--eeprom``. The link cannot read EEPROM: ``diff``
knows the EEPROM set only when the robot booted from it and RAM has not
changed since (the HELLO's hash and source), and says so otherwise.
Output is stdout; errors are one line (``cli.main`` turns them into exit 1).
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from groundstation.errors import LinkError
from groundstation.params_file import (
    FieldDifference,
    ParamsFileError,
    differences,
    read_params_file,
    write_params_file,
)
from protocol.messages import Params, params_hash
from protocol.spec import ParamSource

if TYPE_CHECKING:
    from groundstation.robot import Robot
    from groundstation.session import Session

__all__ = ["ParamsAction", "run_params_command"]

ParamsAction = Literal["save", "load", "diff"]

ANSWER_TIMEOUT_S = 10.0


@dataclass(frozen=True, slots=True)
class _Robot:
    session: Session
    where: str  # "the simulated robot" or the port
    ram: Params
    eeprom: Params | None
    eeprom_note: str


def _wait_ram(session: Session) -> Params:
    deadline = time.monotonic() + ANSWER_TIMEOUT_S
    while time.monotonic() < deadline:
        applied = session.params_state().applied
        if applied is not None:
            return applied
        time.sleep(0.05)
    msg = f"{session.url}: no answer to PARAM_GET within {ANSWER_TIMEOUT_S:g} s"
    raise LinkError(msg)


def _eeprom(session: Session, ram: Params) -> tuple[Params | None, str]:
    """The EEPROM set as far as the HELLO tells it, and a line saying how it is known."""
    hello = session.snapshot().hello
    if hello is None:
        return None, "EEPROM: unknown (no HELLO)"
    if hello.param_source != ParamSource.EEPROM:
        return None, "EEPROM: no valid set (the robot booted from its defaults)"
    if hello.param_hash == params_hash(ram):
        return ram, "EEPROM: the set the robot booted with, unchanged in RAM since"
    return None, (
        "EEPROM: unknown (the robot booted from it, but RAM has changed since; "
        "the link cannot read EEPROM)"
    )


@contextlib.contextmanager
def _connect(serial: str | None, robot_file: Robot | None) -> Iterator[_Robot]:
    from groundstation.session import Session

    with contextlib.ExitStack() as stack:
        if serial is not None:
            session = Session(serial)
            where = serial
        else:
            from groundstation.robot import load_robot
            from groundstation.robot.firmware_params import params_for_robot
            from groundstation.sim import SimConfig, SimulatedRobot
            from groundstation.sim.headless import design_for_sim

            robot = robot_file if robot_file is not None else load_robot()
            sim = stack.enter_context(SimulatedRobot(config=SimConfig.from_robot(robot)))
            session = Session(sim.port)
            where = f"the simulated robot ({robot.name})"
        stack.callback(session.close)
        session.start()
        ram = _wait_ram(session)
        if serial is None:  # the simulated robot runs its file's set, as in `ui --sim`
            design = design_for_sim(robot, "dc")
            result = session.set_params(params_for_robot(robot, design, base=ram), timeout_s=5.0)
            if not result.ok or result.applied is None:
                msg = f"the robot file's set was refused: {result.reason}"
                raise LinkError(msg)
            ram = result.applied
        eeprom, note = _eeprom(session, ram)
        yield _Robot(session, where, ram, eeprom, note)


def _table(rows: list[FieldDifference], columns: tuple[str, ...]) -> list[str]:
    def cell(v: float | None) -> str:
        return "?" if v is None else f"{v:g}"

    head = f"{'field':<18} {'unit':<12} " + " ".join(f"{c:>12}" for c in columns)
    out = [head]
    for row in rows:
        cells = " ".join(f"{cell(v):>12}" for v in row.values)
        out.append(f"{row.name:<18} {row.unit:<12} {cells}")
    return out


def run_params_command(
    action: ParamsAction,
    path: Path,
    *,
    serial: str | None,
    robot_file: Robot | None = None,
    overwrite: bool = False,
    eeprom: bool = False,
) -> None:
    """``groundstation params save|load|diff FILE (--serial PORT | --sim)``.

    Raises
    ------
    GroundstationError
        One line: the port, no answer, the file (unreadable, unknown field, a value
        out of bounds), or the robot's refusal of a loaded set.

    """
    if action in ("load", "diff"):
        read_params_file(path, base=Params.defaults())  # a wrong file fails before connecting
    out = sys.stdout.write
    with _connect(serial, robot_file) as robot:
        if action == "save":
            source = f"RAM set of {robot.where}"
            write_params_file(path, robot.ram, source=source, overwrite=overwrite)
            out(f"saved the {source} (hash 0x{params_hash(robot.ram):08x}) to {path}\n")
            return
        wanted = read_params_file(path, base=robot.ram)
        if action == "diff":
            sets = {
                "file": wanted,
                "RAM": robot.ram,
                "EEPROM": robot.eeprom,
                "defaults": Params.defaults(),
            }
            rows = differences(sets)
            out(f"{path} against {robot.where}: {len(rows)} fields differ\n")
            if rows:
                out("\n".join(_table(rows, tuple(sets))) + "\n")
            out(robot.eeprom_note + "\n")
            return
        rows = differences({"RAM": robot.ram, "file": wanted})
        if not rows:
            out(f"{robot.where} runs {path}'s set already (hash 0x{params_hash(wanted):08x})\n")
        else:
            result = robot.session.set_params(wanted, timeout_s=5.0)
            if not result.ok:
                msg = f"{path}: the set was not applied: {result.reason}"
                raise ParamsFileError(msg)
            out("\n".join(_table(rows, ("was", "now"))) + "\n")
            out(f"applied {path} to RAM (hash 0x{params_hash(wanted):08x})\n")
        if eeprom:
            saved = robot.session.save_params()
            if not saved.ok:
                msg = f"SAVE to EEPROM refused: {saved.reason}"
                raise LinkError(msg)
            out("saved to EEPROM\n")
        else:
            out("not saved to EEPROM (add --eeprom; the robot boots with its EEPROM set)\n")
