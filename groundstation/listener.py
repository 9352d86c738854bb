"""The seam between the session and what consumes it (recorder, UI).

The session calls every registered ``SessionListener`` from its own thread;
listeners must return quickly and never block on I/O they do not own.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol

if TYPE_CHECKING:
    from groundstation.link.stats import LinkStats
    from protocol.codec import Received

EventLevel = Literal["debug", "info", "warning", "error"]


@dataclass(frozen=True, slots=True)
class StationEvent:
    """Something worth a line in the log: a connect, a fault, a gain change, a push.

    Attributes
    ----------
    level
        Severity, mapped to ``foxglove.Log`` levels by the recorder.
    source
        The part that raised it: ``"link"``, ``"params"``, ``"command"``, ``"robot"``,
        ``"sim"``, ``"record"``, ``"ui"``.
    code
        A machine-readable kind, e.g. ``"connected"``, ``"disconnected"``, ``"reboot"``,
        ``"params_applied"``, ``"params_rejected"``, ``"mode"``, ``"fault"``, ``"push"``.
    text
        One human-readable line.

    """

    level: EventLevel
    source: str
    code: str
    text: str


@dataclass(frozen=True, slots=True)
class SimTruth:
    """The simulated plant's true state at one step (simulation only).

    The drive's fields (signed duties, motor currents, battery terminal voltage, the
    force-equivalent acting on the plant) are the simulator's DC motor model's; with the
    ideal force source the currents are 0 and ``v_batt_v`` the open-circuit voltage.
    """

    t_sim_s: float
    phi_deg: float
    phi_dot_dps: float
    x_m: float
    x_dot_mps: float
    duty_left: float = 0.0
    duty_right: float = 0.0
    i_left_a: float = 0.0
    i_right_a: float = 0.0
    v_batt_v: float = 0.0
    u_delivered_n: float = 0.0


class SessionListener(Protocol):
    """What the session calls; ``t_ns`` is station receive time in ns since the Unix epoch."""

    def on_received(self, t_ns: int, received: Received) -> None:
        """Every decoded frame from the robot, in order."""

    def on_event(self, t_ns: int, event: StationEvent) -> None:
        """A station-side event (link, parameters, commands, robot mode, sim)."""

    def on_link_stats(self, t_ns: int, stats: LinkStats) -> None:
        """Link statistics, once per second."""

    def on_truth(self, t_ns: int, truth: SimTruth) -> None:
        """The simulated plant's true state (simulation only)."""
