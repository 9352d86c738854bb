"""``groundstation identify``: the plant fitted to a recording, printed, and written back.

Light at import (typer's ``--help`` stays fast); the fit's imports happen in the call.
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["plot_path", "run_identify_command"]


def plot_path(recording: Path, write_robot: Path | None) -> Path:
    """Where ``--plot`` writes: beside ``--write-robot``'s file, else beside the recording."""
    if write_robot is not None:
        return write_robot.with_suffix(".png")
    return recording.with_name(recording.name.removesuffix(".mcap") + ".identify.png")


def run_identify_command(
    recording: Path,
    *,
    as_json: bool = False,
    write_robot: Path | None = None,
    robot_path: Path | None = None,
    plot: bool = False,
) -> None:
    """Fit the plant to ``recording`` and print it (one JSON object with ``as_json``).

    Raises
    ------
    GroundstationError
        Why the recording cannot be fitted or trusted, or a file cannot be read or written
        (one line; the CLI prints it and exits 1).

    """
    import typer

    from groundstation.identify.data import load_session
    from groundstation.identify.fit import fit_plant
    from groundstation.robot import load_robot

    given = load_robot(robot_path) if robot_path is not None else None
    session = load_session(recording, given)
    fit = fit_plant(session)
    written = None
    if write_robot is not None:
        from groundstation.identify.robot_file import write_identified_robot

        written = write_identified_robot(
            session.robot, fit.a21, fit.b2, fit.coulomb_motor_n_m, write_robot
        )
    picture = None
    if plot:
        from groundstation.identify.plot import write_validation_plot

        picture = write_validation_plot(fit, plot_path(recording, write_robot))
    if as_json:
        out: dict[str, object] = dict(fit.as_dict())
        out["robot_file"] = str(write_robot) if written is not None else None
        out["plot"] = str(picture) if picture is not None else None
        typer.echo(json.dumps(out))
        return
    for line in fit.lines():
        typer.echo(line)
    if written is not None:
        typer.echo(
            f"wrote {write_robot} ({written.name}: com_height_m {written.body.com_height_m:.5g}, "
            f"inertia_kg_m2 {written.body.inertia_kg_m2:.5g}); design for it: "
            f"groundstation design --robot {write_robot}"
        )
    if picture is not None:
        typer.echo(f"validation plot: {picture}")
