"""The ``groundstation`` command: one thin function per subcommand.

Each command parses its options (typer), calls into the package, and turns
the project's errors into a one-line message and an exit code: 0 ok,
1 runtime error, 2 usage error. Heavy imports happen inside the commands so
that ``--help`` stays fast.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal, NoReturn

import typer
from typer.exceptions import TyperException

from groundstation.errors import GroundstationError

if TYPE_CHECKING:
    from groundstation.robot import Robot

app = typer.Typer(
    name="groundstation",
    help="Telemetry ground station for a two-wheeled LQG balancing robot.",
    no_args_is_help=False,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _fail(message: str, code: int) -> NoReturn:
    sys.stderr.write(f"groundstation: {message}\n")
    raise SystemExit(code)


@app.callback(invoke_without_command=True)
def _default(ctx: typer.Context) -> None:
    """With no command: the simulated robot and the live UI on http://127.0.0.1:8080."""
    if ctx.invoked_subcommand is None:
        ctx.invoke(ui)


def _two_or_four(value: int) -> int:
    if value not in (2, 4):
        raise typer.BadParameter(f"--states must be 2 or 4, not {value}")
    return value


def _wheeled_or_cart(value: str) -> str:
    if value not in ("wheeled", "cart"):
        raise typer.BadParameter(f"--model must be wheeled or cart, not {value!r}")
    return value


RobotFileOption = Annotated[
    Path | None,
    typer.Option(help="The robot file (default: the paper's robot, robots/paper.toml)."),
]
"""``--robot FILE`` of every command that needs a robot."""

TokenFileOption = Annotated[
    Path | None,
    typer.Option(
        help="With --allow-remote: the token (first line) instead of a new random one "
        "(or set GROUNDSTATION_TOKEN)."
    ),
]
"""``--token-file`` of the commands that serve a page (``ui``, ``replay``)."""

RemoteNameOption = Annotated[
    list[str] | None,
    typer.Option(help="With --allow-remote: a host name remote browsers use (repeatable)."),
]
"""``--remote-name`` of the commands that serve a page."""


def _dc_or_ideal_force(value: str) -> str:
    if value not in ("dc", "ideal_force"):
        raise typer.BadParameter(f"--motor-model must be dc or ideal_force, not {value!r}")
    return value


def _two_or_four_or_file(value: int | None) -> int | None:
    return None if value is None else _two_or_four(value)


@app.command()
def design(  # noqa: PLR0917 (typer maps each option to a parameter)
    robot: RobotFileOption = None,
    model: Annotated[
        str,
        typer.Option(
            callback=_wheeled_or_cart,
            help="wheeled: the two-wheeled robot; cart: the paper's cart-pendulum "
            "(reproduces its Tables 2 and 3).",
        ),
    ] = "wheeled",
    q11: Annotated[
        float | None, typer.Option(help="LQR weight on phi (rad^2); default the file's.")
    ] = None,
    q22: Annotated[
        float | None, typer.Option(help="LQR weight on phi_dot ((rad/s)^2); default the file's.")
    ] = None,
    r: Annotated[float | None, typer.Option(help="LQR weight on u; default the file's.")] = None,
    rate: Annotated[
        float | None, typer.Option(help="Design a discrete LQR at this loop rate (Hz).")
    ] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    states: Annotated[
        int | None,
        typer.Option(
            callback=_two_or_four_or_file,
            help="2: (phi, phi_dot); 4: with x and x_dot. Default: 4 if the file weights "
            "position (q_x or q_xdot > 0), else 2.",
        ),
    ] = None,
    qx: Annotated[
        float | None,
        typer.Option(
            "--q-x", "--qx", help="LQR weight on x (m^2), 4 states; default the file's, else 0.1."
        ),
    ] = None,
    qxdot: Annotated[
        float | None,
        typer.Option(
            "--q-xdot",
            "--qxdot",
            help="LQR weight on x_dot ((m/s)^2), 4 states; default the file's, else 0.",
        ),
    ] = None,
    b: Annotated[
        float | None,
        typer.Option(help="Rolling friction b (N s/m), 4 states; default the file's."),
    ] = None,
    tilt_deg: Annotated[
        float, typer.Option(help="Initial tilt (deg) for the optimal cost x0'Px0.")
    ] = 5.0,
) -> None:
    """Design LQR gains for a robot file's model (default: the paper's robot) and check them."""
    from groundstation.design.report import run_design_command

    run_design_command(
        robot_path=robot,
        model="cart" if model == "cart" else "wheeled",
        q11=q11,
        q22=q22,
        r=r,
        rate_hz=rate,
        as_json=json_out,
        states=states,
        qx=qx,
        qxdot=qxdot,
        b=b,
        tilt_deg=tilt_deg,
    )


@app.command()
def inspect(
    file: Annotated[Path, typer.Argument(help="A recording (.mcap, or an unfinished .mcap.part).")],
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Summarise a recording: duration, topics, losses, gains, J, settling, pushes."""
    from groundstation.record.commands import run_inspect_command

    run_inspect_command(file, as_json=json_out)


@app.command()
def export(
    file: Annotated[Path, typer.Argument(help="A recording (.mcap).")],
    csv_dir: Annotated[Path, typer.Option("--csv", help="Write one CSV per topic here.")],
) -> None:
    """Export a recording as one CSV file per topic."""
    from groundstation.record.commands import run_export_command

    run_export_command(file, csv_dir=csv_dir)


@app.command()
def salvage(
    path: Annotated[Path, typer.Argument(help="An unfinished recording (NAME.mcap.part).")],
    output: Annotated[Path | None, typer.Option(help="Where to write (default NAME.mcap).")] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing output.")] = False,
    force: Annotated[
        bool, typer.Option(help="Rewrite a complete file too (damaged data section).")
    ] = False,
) -> None:
    """Turn an unfinished or damaged recording into a valid MCAP file, keeping all that is intact.

    Damaged chunks are skipped and reported (byte range, time range, messages
    per topic where known); the source is never changed, and a .part is
    deleted only when nothing in it was damaged. Exit code 3: a valid file
    was written but damaged data was skipped (the source is kept).
    """
    from groundstation.record.commands import run_salvage_command

    code = run_salvage_command(path, output=output, overwrite=overwrite, force=force)
    if code:
        raise SystemExit(code)


@app.command()
def ports(
    json_out: Annotated[bool, typer.Option("--json", help="Print a JSON array.")] = False,
) -> None:
    """List serial ports with their USB ids (device, description, VID:PID, serial number)."""
    from groundstation.link.ports_report import print_ports

    print_ports(as_json=json_out)


@app.command()
def ui(  # noqa: PLR0917 (typer maps each option to a parameter)
    serial: Annotated[
        str | None, typer.Option(help="The robot's serial port (default: the simulated robot).")
    ] = None,
    sim: Annotated[bool, typer.Option("--sim", help="The simulated robot (the default).")] = False,
    host: Annotated[str, typer.Option(help="Interface to serve the UI on.")] = "127.0.0.1",
    http_port: Annotated[int, typer.Option(help="HTTP port of the UI.")] = 8080,
    allow_remote: Annotated[
        bool,
        typer.Option(
            "--allow-remote",
            help="Allow a --host other than loopback; every client then needs the printed token.",
        ),
    ] = False,
    token_file: TokenFileOption = None,
    remote_name: RemoteNameOption = None,
    read_only: Annotated[
        bool, typer.Option("--read-only", help="Serve the dashboard without any control.")
    ] = False,
    record: Annotated[
        Path | None, typer.Option(help="Record every session into this directory.")
    ] = None,
    duration: Annotated[
        float | None, typer.Option(help="Stop after this many seconds (default: Ctrl-C).")
    ] = None,
    robot: RobotFileOption = None,
    motor_model: Annotated[
        str,
        typer.Option(
            callback=_dc_or_ideal_force,
            help="The simulated robot's drive: dc (the robot file's motors) or ideal_force "
            "(the paper's exact force on a cart).",
        ),
    ] = "dc",
) -> None:
    """The live web UI for a real robot (--serial PORT) or the simulated one (--sim).

    The simulated robot is the robot file's, armed with the gains its weights design; a
    real robot's parameters are compared with the file (and never changed without Apply).
    """
    from groundstation.ui.ui_options import ui_option_problem

    # Before the robot file, the simulator or the server: a wrong option answers at once.
    problem = ui_option_problem(
        serial=serial,
        http_port=http_port,
        allow_remote=allow_remote,
        token_file=token_file,
        remote_names=tuple(remote_name or ()),
        sim=sim,
        host=host,
    )
    if problem is not None:
        _fail(problem.reason, problem.exit_code)
    from groundstation.robot import load_robot
    from groundstation.ui.run import run_ui_command

    described = load_robot(robot)
    run_ui_command(
        robot=described,
        motor_model="ideal_force" if motor_model == "ideal_force" else "dc",
        serial=serial,
        sim=sim,
        host=host,
        http_port=http_port,
        allow_remote=allow_remote,
        read_only=read_only,
        record_dir=record,
        duration_s=duration,
        token_file=token_file,
        remote_names=tuple(remote_name or ()),
    )


@app.command()
def replay(  # noqa: PLR0917 (typer maps each option to a parameter)
    file: Annotated[Path, typer.Argument(help="A recording (.mcap).")],
    compare: Annotated[
        Path | None, typer.Option(help="A second recording to overlay on the plots.")
    ] = None,
    align: Annotated[
        str, typer.Option(help="Compare aligned by the first 'release' or by the 'start'.")
    ] = "release",
    host: Annotated[str, typer.Option(help="Interface to serve the UI on.")] = "127.0.0.1",
    http_port: Annotated[int, typer.Option(help="HTTP port of the UI.")] = 8080,
    allow_remote: Annotated[
        bool,
        typer.Option(
            "--allow-remote",
            help="Allow a --host other than loopback; every client then needs the token "
            "in the printed URL.",
        ),
    ] = False,
    token_file: TokenFileOption = None,
    remote_name: RemoteNameOption = None,
) -> None:
    """Review a recording in the browser: timeline, 3D, plots, compare, what-if, export."""
    from groundstation.ui.review.run import run_replay_command

    if align not in ("release", "start"):
        _fail(f"--align {align!r}: use release or start", 2)
    if not allow_remote and (token_file is not None or remote_name):
        _fail("--token-file and --remote-name are for --allow-remote", 2)
    run_replay_command(
        file,
        compare=compare,
        host=host,
        http_port=http_port,
        allow_remote=allow_remote,
        align=align,
        token_file=token_file,
        remote_names=tuple(remote_name or ()),
    )


@app.command()
def sweep(  # noqa: PLR0917 (typer maps each option to a parameter)
    q11: Annotated[
        str | None, typer.Option(help="Q11 values, comma-separated (default 1650).")
    ] = None,
    q22: Annotated[
        str | None, typer.Option(help="Q22 values, comma-separated (default 25).")
    ] = None,
    r: Annotated[str | None, typer.Option(help="R values, comma-separated (default 3).")] = None,
    paper: Annotated[
        bool, typer.Option("--paper", help="The paper's five rows (Tables 2 and 3).")
    ] = False,
    sim: Annotated[
        bool, typer.Option("--sim", help="On the simulated robot (the default and only target).")
    ] = False,
    out: Annotated[
        Path | None, typer.Option(help="Directory for the recordings, table and plot.")
    ] = None,
    duration: Annotated[float, typer.Option(help="Seconds of each run after the release.")] = 30.0,
    push_at: Annotated[
        float, typer.Option(help="Push this many seconds after the release (0: no push).")
    ] = 25.0,
    push: Annotated[float, typer.Option(help="The push: phi_dot += this (rad/s).")] = 3.0,
    tilt: Annotated[float, typer.Option(help="Release tilt (deg).")] = 5.0,
    seed: Annotated[int, typer.Option(help="Noise seed of the simulated robot.")] = 1,
    realtime: Annotated[
        bool, typer.Option("--realtime", help="Run the simulator in real time, not fast.")
    ] = False,
    robot: RobotFileOption = None,
    motor_model: Annotated[
        str | None,
        typer.Option(
            help="dc: the robot file's DC motors (default); ideal_force: the paper's exact "
            "force on a cart (the default with --paper: the paper's experiment).",
        ),
    ] = None,
) -> None:
    """Run LQR candidates on the simulated robot; print the paper's table (Markdown, CSV)."""
    from groundstation.review.commands import (
        candidates_from_options,
        default_out_dir,
        run_sweep_command,
    )
    from groundstation.review.sweep import SweepConfig
    from groundstation.robot import load_robot

    del sim  # runs always go to the simulated robot: a sweep must not arm a real one
    if motor_model is not None:
        _dc_or_ideal_force(motor_model)
    drive = motor_model or ("ideal_force" if paper else "dc")
    candidates = candidates_from_options(q11, q22, r, paper=paper)
    config = SweepConfig(
        robot=load_robot(robot),
        motor_model="ideal_force" if drive == "ideal_force" else "dc",
        out_dir=out if out is not None else default_out_dir(),
        duration_s=duration,
        push_at_s=push_at if push_at > 0 else None,
        push_rad_s=push,
        tilt_deg=tilt,
        seed=seed,
        fast=not realtime,
    )
    run_sweep_command(candidates, config)


@app.command()
def sim(  # noqa: PLR0917 (typer maps each option to a parameter)
    headless: Annotated[
        bool, typer.Option("--headless", help="No UI: run, report each second, summarise.")
    ] = False,
    duration: Annotated[float, typer.Option(help="Robot seconds to run after arming.")] = 10.0,
    record: Annotated[
        Path | None, typer.Option(help="Record the session (with /sim/truth) to FILE.mcap.")
    ] = None,
    push: Annotated[
        list[str] | None,
        typer.Option(help="A push T:RATE (robot time in s : rad/s added to phi_dot); repeat."),
    ] = None,
    tilt: Annotated[float, typer.Option(help="Initial tilt (deg), held until armed.")] = 5.0,
    seed: Annotated[int, typer.Option(help="Noise seed of the simulated robot.")] = 1,
    fast: Annotated[bool, typer.Option("--fast", help="Free running, not real time.")] = False,
    robot: RobotFileOption = None,
    motor_model: Annotated[
        str,
        typer.Option(
            callback=_dc_or_ideal_force,
            help="dc: DC gear motors behind an H-bridge (the robot file's); ideal_force: "
            "the paper's exact force on a cart, for comparisons with the paper.",
        ),
    ] = "dc",
    identify_run: Annotated[
        bool,
        typer.Option(
            "--identify-run",
            help="An identification run (needs --record, at most 60 s): arm, add the "
            "firmware's bounded PRBS to u and push, record; fit it with 'groundstation "
            "identify'.",
        ),
    ] = False,
) -> None:
    """Run the simulated robot with the station's link: arm, push, summarise (--headless).

    Before arming, the robot gets the gains designed from its file's weights (printed).
    """
    from groundstation.errors import SimError
    from groundstation.robot import load_robot
    from groundstation.sim.headless import Push, run_headless

    if not headless:
        _fail("sim needs --headless (the UI on the simulated robot is 'groundstation ui')", 2)
    try:
        pushes = [Push.parse(p) for p in push or []]
    except SimError as exc:
        _fail(str(exc), 2)
    described = load_robot(robot)
    if identify_run:
        _identification_run(
            described,
            duration,
            record,
            seed,
            fast=fast,
            tilt_deg=tilt,
            pushed=bool(push),
            motor_model=motor_model,
        )
        return
    summary = run_headless(
        duration_s=duration,
        pushes=pushes,
        tilt_deg=tilt,
        seed=seed,
        record=record,
        fast=fast,
        progress=typer.echo,
        robot_file=described,
        motor_model="ideal_force" if motor_model == "ideal_force" else "dc",
    )
    for line in summary.lines():
        typer.echo(line)


def _identification_run(
    described: Robot,
    duration: float,
    record: Path | None,
    seed: int,
    *,
    fast: bool,
    tilt_deg: float,
    pushed: bool,
    motor_model: str,
) -> None:
    from groundstation.identify.run import run_identification

    if record is None:
        _fail("--identify-run needs --record FILE.mcap (the fit reads the recording)", 2)
    if pushed or motor_model != "dc":
        _fail("--identify-run pushes on its own, on DC motors: drop --push/--motor-model", 2)
    run = run_identification(
        described, duration, record, seed, fast=fast, tilt_deg=tilt_deg, progress=typer.echo
    )
    for line in run.lines():
        typer.echo(line)


@app.command()
def identify(
    file: Annotated[
        Path,
        typer.Argument(
            help="A recording (.mcap): an identification run, or the robot balancing under pushes."
        ),
    ],
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    write_robot: Annotated[
        Path | None,
        typer.Option(help="Write the identified robot file here (l and I solved for a21, b2)."),
    ] = None,
    robot: Annotated[
        Path | None,
        typer.Option(help="The robot file the recording must be of (default: the one it holds)."),
    ] = None,
    plot: Annotated[
        bool, typer.Option("--plot", help="Write the held-out validation plot (PNG) beside it.")
    ] = False,
) -> None:
    """Identify the plant from a recording: a21, b2 and the friction, with uncertainty."""
    from groundstation.identify.command import run_identify_command

    run_identify_command(
        file, as_json=json_out, write_robot=write_robot, robot_path=robot, plot=plot
    )


@app.command()
def bringup(  # noqa: PLR0917 (typer maps each option to a parameter)
    serial: Annotated[str | None, typer.Option(help="The robot's serial port (or --sim).")] = None,
    sim: Annotated[
        bool, typer.Option("--sim", help="The simulated robot of the file, its [sim.miswire].")
    ] = False,
    robot: RobotFileOption = None,
    yes: Annotated[
        bool, typer.Option("--yes", help="Answer the questions (the simulator and a jig).")
    ] = False,
    write: Annotated[
        bool, typer.Option("--write", help="Write what was found into the file's [wiring].")
    ] = False,
    seed: Annotated[int, typer.Option(help="Noise seed of the simulated robot.")] = 1,
) -> None:
    """Find the robot's wiring and mounting mistakes before its first ARM (guided steps)."""
    from groundstation.bringup.prompt import PromptHand
    from groundstation.bringup.run import run_bringup
    from groundstation.robot import load_robot

    if sim == (serial is not None):
        _fail("bringup needs exactly one of --serial PORT and --sim", 2)
    report = run_bringup(
        load_robot(robot),
        serial_port=serial,
        hand=PromptHand(yes=yes, say=typer.echo),
        write=write,
        seed=seed,
        progress=typer.echo,
    )
    for line in report.summary():
        typer.echo(line)
    if not report.ok:
        raise typer.Exit(1)


@app.command()
def flash(
    serial: Annotated[str, typer.Option(help="The robot's serial port, e.g. /dev/ttyACM0.")],
    hex_file: Annotated[
        Path | None,
        typer.Option("--hex", help="Image to write (default: firmware/build/robot.hex, built)."),
    ] = None,
) -> None:
    """Build the firmware if needed and flash it through the Arduino bootloader (avrdude)."""
    from groundstation.flash import flash as flash_robot

    result = flash_robot(serial, hex_path=hex_file)
    typer.echo(f"flashed {result.image_bytes} bytes from {result.hex_path} to {result.port}")


params_app = typer.Typer(
    help="Save a robot's whole parameter set to TOML, load one, compare one.",
    no_args_is_help=True,
)
app.add_typer(params_app, name="params")

ParamsFileArg = Annotated[Path, typer.Argument(help="The parameter file (TOML).")]
ParamsSerialOption = Annotated[str | None, typer.Option(help="The robot's serial port (or --sim).")]
ParamsSimOption = Annotated[
    bool, typer.Option("--sim", help="The simulated robot, running its robot file's set.")
]


def _params(
    action: Literal["save", "load", "diff"],
    file: Path,
    serial: str | None,
    sim: bool,
    robot: Path | None,
    **options: bool,
) -> None:
    from groundstation.params_command import run_params_command
    from groundstation.robot import load_robot

    if (serial is None) == (not sim):
        _fail(f"params {action} needs one of --serial PORT and --sim", 2)
    if serial is not None and robot is not None:
        _fail("--robot is the simulated robot's file: use it with --sim", 2)
    described = load_robot(robot) if sim else None
    run_params_command(action, file, serial=serial, robot_file=described, **options)


@params_app.command("save")
def params_save(
    file: ParamsFileArg,
    serial: ParamsSerialOption = None,
    sim: ParamsSimOption = False,
    robot: RobotFileOption = None,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing file.")] = False,
) -> None:
    """Write the set the robot runs (RAM) to FILE, every field with its unit and bounds."""
    _params("save", file, serial, sim, robot, overwrite=overwrite)


@params_app.command("load")
def params_load(
    file: ParamsFileArg,
    serial: ParamsSerialOption = None,
    sim: ParamsSimOption = False,
    robot: RobotFileOption = None,
    eeprom: Annotated[
        bool, typer.Option("--eeprom", help="Also save the set to EEPROM (kept at boot).")
    ] = False,
) -> None:
    """Apply FILE's fields over the robot's RAM set (checked like every set; RAM only)."""
    _params("load", file, serial, sim, robot, eeprom=eeprom)


@params_app.command("diff")
def params_diff(
    file: ParamsFileArg,
    serial: ParamsSerialOption = None,
    sim: ParamsSimOption = False,
    robot: RobotFileOption = None,
) -> None:
    """The fields on which FILE, the robot's RAM set, its EEPROM set and the defaults differ."""
    _params("diff", file, serial, sim, robot)


def main(argv: list[str] | None = None) -> None:
    """Run the command line; never show a traceback for a user's mistake."""
    try:
        app(args=argv, prog_name="groundstation", standalone_mode=False)
    except typer.Exit as exc:
        raise SystemExit(exc.exit_code) from None
    except (typer.Abort, KeyboardInterrupt):
        _fail("interrupted", 130)
    except TyperException as exc:
        # Usage errors carry exit code 2; the library's multi-line box is not shown.
        lines = exc.format_message().splitlines() or ["invalid usage"]
        hint = " (see --help)" if exc.exit_code == 2 else ""
        _fail(lines[0] + hint, exc.exit_code)
    except GroundstationError as exc:
        _fail(str(exc), 1)
