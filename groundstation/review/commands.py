"""The ``sweep`` command behind ``groundstation.cli``: progress on stderr, the table on stdout.

Files written to ``--out DIR``: one recording per run
(``run-NN-<candidate>.mcap``), ``sweep.md`` (Markdown table), ``sweep.csv``,
``sweep.svg`` (tilt and J after the release, one line per candidate; an SVG
file: text and lines, no plotting dependency) and ``sweep_tilt.png`` (the
tilt panel, drawn by ``groundstation.review.png``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from groundstation.review.png import PlotSeries, plot_png
from groundstation.review.sweep import (
    PALETTE,
    PAPER_CANDIDATES,
    Candidate,
    SweepConfig,
    SweepProgress,
    SweepRow,
    csv_text,
    grid,
    markdown_table,
    parse_values,
    run_sweep,
    svg_plot,
)

__all__ = ["candidates_from_options", "run_sweep_command", "tilt_png"]


def candidates_from_options(
    q11: str | None, q22: str | None, r: str | None, *, paper: bool
) -> list[Candidate]:
    """``--paper`` (the five rows of Tables 2/3) or the cartesian grid of the three lists."""
    if paper:
        if q11 or q22 or r:
            from groundstation.errors import DesignError

            raise DesignError("--paper runs the paper's five rows: drop --q11/--q22/--r")
        return list(PAPER_CANDIDATES)
    return grid(
        parse_values(q11 or "1650", "q11"),
        parse_values(q22 or "25", "q22"),
        parse_values(r or "3", "r"),
    )


def tilt_png(rows: list[SweepRow]) -> bytes:
    """The tilt of every run on a common time grid, as PNG."""
    runs = [row for row in rows if row.t_s.size > 1]
    if not runs:
        return plot_png(np.array([0.0, 1.0]), [], title="SWEEP: NO RUN ARMED")
    t_end = min(float(row.t_s[-1]) for row in runs)
    t = np.linspace(0.0, t_end, 1000)
    series = [
        PlotSeries(
            f"R{row.candidate.r:g} Q{row.candidate.q11:g}/{row.candidate.q22:g}",
            np.interp(t, row.t_s, row.angle_deg),
            PALETTE[k % len(PALETTE)],
        )
        for k, row in enumerate(runs)
    ]
    return plot_png(t, series, title="TILT (DEG) AFTER THE RELEASE", width=900, height=380)


def run_sweep_command(candidates: list[Candidate], config: SweepConfig) -> list[SweepRow]:
    """``groundstation sweep``: run, print Markdown then CSV, write the files."""
    config.check()
    console = Console(stderr=True)
    console.print(
        f"sweep: {len(candidates)} candidates, {config.duration_s:g} s each"
        + (f", push {config.push_rad_s:g} rad/s at {config.push_at_s:g} s" if config.push_at_s
           else "")
        + f", seed {config.seed}, release tilt {config.tilt_deg:g} deg -> {config.out_dir}",
        highlight=False,
    )  # fmt: skip
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.1f}/{task.total:.0f} s"),
        TimeElapsedColumn(),
        console=console,
    ) as bar:
        total = bar.add_task("all runs", total=len(candidates) * config.duration_s)
        current = bar.add_task("", total=config.duration_s)

        def progress(p: SweepProgress) -> None:
            c = p.candidate
            bar.update(
                current,
                completed=p.run_s,
                description=f"run {p.index}/{p.total} Q11={c.q11:g} Q22={c.q22:g} R={c.r:g}",
            )
            bar.update(total, completed=(p.index - 1) * config.duration_s + p.run_s)
            if p.row is not None:
                bar.console.print(
                    f"run {p.index}/{p.total}: K=({p.row.k1:.4f}, {p.row.k2:.4f}) "
                    f"J={p.row.J if p.row.J is None else round(p.row.J, 2)} {p.row.outcome}",
                    highlight=False,
                )

        rows = run_sweep(candidates, config, progress=progress)
    table = markdown_table(rows)
    csv = csv_text(rows)
    out = config.out_dir
    (out / "sweep.md").write_text(table + "\n", encoding="utf-8")
    (out / "sweep.csv").write_text(csv, encoding="utf-8")
    (out / "sweep.svg").write_text(svg_plot(rows), encoding="utf-8")
    (out / "sweep_tilt.png").write_bytes(tilt_png(rows))
    sys.stdout.write(table + "\n\n" + csv)
    console.print(
        f"wrote {out / 'sweep.md'}, sweep.csv, sweep.svg, sweep_tilt.png and "
        f"{sum(1 for r in rows if r.file)} recordings",
        highlight=False,
    )
    return rows


def default_out_dir() -> Path:
    """``sweeps/sweep-YYYYmmdd-HHMMSS`` under the current directory."""
    from datetime import UTC, datetime

    return Path("sweeps") / datetime.now(UTC).strftime("sweep-%Y%m%d-%H%M%S")
