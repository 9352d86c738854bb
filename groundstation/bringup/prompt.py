"""The user's hands on a real robot: each step says what to do and waits for Enter."""

from __future__ import annotations

from collections.abc import Callable

__all__ = [
    "LIFT_WHEELS",
    "ROLL_FORWARD",
    "STAND_UPRIGHT",
    "PromptHand",
    "tilt_forward_text",
]

STAND_UPRIGHT = "Hold the robot upright and still"
LIFT_WHEELS = "Lift the robot (or put it on a stand) so that both wheels turn freely"
ROLL_FORWARD = (
    "Put the robot on the floor upright and roll it forward (the way it drives) by about one "
    "wheel turn, then hold it still"
)


def tilt_forward_text(tilt_deg: float) -> str:
    """What a person is asked to do for the IMU step's forward tilt."""
    return f"Tilt the robot about {tilt_deg:.0f} deg forward (the way it drives) and hold it"


class PromptHand:
    """Ask the user to move the robot (``ask`` shows the text and returns when they are done).

    With ``yes`` the questions are answered at once (for a robot on a jig, scripted).
    """

    def __init__(
        self,
        ask: Callable[[str], object] = input,
        *,
        yes: bool = False,
        say: Callable[[str], object] = print,
    ) -> None:
        self._ask = ask
        self._yes = yes
        self._say = say

    def _do(self, text: str) -> None:
        if self._yes:
            self._say(f"{text} [--yes]")
            return
        self._ask(f"{text}, then press Enter ")

    def stand_upright(self) -> None:
        """Hold the robot upright and still."""
        self._do(STAND_UPRIGHT)

    def tilt_forward(self, tilt_deg: float) -> None:
        """Tilt it forward (the way it drives) by about ``tilt_deg`` and hold it there."""
        self._do(tilt_forward_text(tilt_deg))

    def lift_wheels(self) -> None:
        """Lift the robot (or put it on a stand) so both wheels turn freely."""
        self._do(LIFT_WHEELS)

    def guide_on_floor(self) -> bool:
        """A person's hand rolls the robot instead (safer than letting a motor drive it)."""
        return False

    def roll_forward(self) -> None:
        """Roll it forward on the floor about one wheel turn, upright, and stop."""
        self._do(ROLL_FORWARD)
