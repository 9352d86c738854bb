"""The ``inspect``, ``export`` and ``salvage`` commands behind ``groundstation.cli``.

Output goes to stdout (the commands' job); errors are ``RecordError`` with one
line, which ``cli.main`` prints and turns into exit code 1. ``salvage``
returns 3 when it had to skip damaged data (``SALVAGE_DAMAGED_EXIT``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Final

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from groundstation.errors import RecordError
from groundstation.record.export import export_csv
from groundstation.record.reader import open_recording
from groundstation.record.salvage import salvage
from groundstation.record.summary import summarize

__all__ = [
    "SALVAGE_DAMAGED_EXIT",
    "run_export_command",
    "run_inspect_command",
    "run_salvage_command",
]


def run_inspect_command(path: Path, *, as_json: bool) -> None:
    """``groundstation inspect FILE [--json]``."""
    with open_recording(path) as recording:
        summary = summarize(recording)
    if as_json:
        sys.stdout.write(json.dumps(summary.to_dict(), indent=2) + "\n")
        return
    sys.stdout.write("\n".join(summary.lines()) + "\n")


def run_export_command(path: Path, *, csv_dir: Path) -> None:
    """``groundstation export FILE --csv DIR``: a CSV per topic, with a progress bar."""
    console = Console(stderr=True)
    with open_recording(path) as recording:
        for note in recording.notes:
            # One line per note, whatever the terminal's width (scripts grep them).
            console.print(f"note: {note}", highlight=False, soft_wrap=True)
        with Progress(
            TextColumn("exporting"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeRemainingColumn(),
            console=console,
            transient=False,
            disable=not console.is_terminal and recording.message_count < 50_000,
        ) as bar:
            task = bar.add_task("export", total=recording.message_count or None)

            def advance(done: int, total: int) -> None:
                bar.update(task, completed=done, total=total or None)

            report = export_csv(recording, csv_dir, progress=advance)
    for topic, file in sorted(report.files.items()):
        sys.stdout.write(f"{file}  {report.rows[topic]} rows  ({topic})\n")
    for topic in report.skipped:
        sys.stdout.write(f"skipped {topic}: not JSON\n")
    if not report.files:
        msg = f"{path}: no JSON messages to export"
        raise RecordError(msg)


SALVAGE_DAMAGED_EXIT: Final = 3
"""``salvage`` wrote a valid file but skipped damaged data (reported; the source is kept)."""


def run_salvage_command(
    path: Path, *, output: Path | None, overwrite: bool, force: bool = False
) -> int:
    """``groundstation salvage PATH [--output FILE] [--overwrite] [--force]``.

    Returns
    -------
    int
        The exit code: 0 when everything that reached the disk intact was
        recovered (a killed recording's cut tail is not damage), 3
        (``SALVAGE_DAMAGED_EXIT``) when damaged data was skipped; the loss
        report is on stdout and the source is kept.

    Raises
    ------
    RecordError
        One line (exit code 1): unreadable, not MCAP, nothing to recover, the
        output exists or cannot be written (a full disk leaves nothing behind).

    """
    report = salvage(path, output, overwrite=overwrite, force=force)
    sys.stdout.write(report.line() + "\n")
    if report.stop_reason:
        sys.stdout.write(f"stopped: {report.stop_reason}\n")
    for topic, count in sorted(report.topics.items()):
        sys.stdout.write(f"  {topic} {count}\n")
    for line in report.repaired:
        sys.stdout.write(f"repaired: {line}\n")
    for line in report.loss_lines():
        sys.stdout.write(line + "\n")
    if report.output is None:
        msg = f"{path}: nothing to recover"
        raise RecordError(msg)
    return SALVAGE_DAMAGED_EXIT if report.damaged else 0
