"""Reproduce the paper's Tables 2 and 3 with the station's LQR design.

Run: ``.venv/bin/python examples/design_paper_gains.py``
"""

from __future__ import annotations

from groundstation.design.lqr import design_lqr

PAPER_ROWS = (
    (1650.0, 25.0, 1.0),
    (1700.0, 30.0, 1.0),
    (1750.0, 35.0, 1.0),
    (1650.0, 25.0, 2.0),
    (1650.0, 25.0, 3.0),
)


def main() -> None:
    """Print K, the slowest pole's settling time and x0'Px0 for each row of the paper."""
    print("| Q11 | Q22 | R | K1 | K2 | settling (s) | x0'Px0 |")
    print("|---|---|---|---|---|---|---|")
    for q11, q22, r in PAPER_ROWS:
        design = design_lqr((q11, q22), r)
        k1, k2 = design.K
        print(
            f"| {q11:g} | {q22:g} | {r:g} | {k1:.4f} | {k2:.4f} "
            f"| {design.settling_time_s:.3f} | {design.cost_x0:.3f} |"
        )


if __name__ == "__main__":
    main()
