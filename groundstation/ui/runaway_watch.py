"""The runaway's early warning: loop time and wheel speed, amber then red.

A robot that rolls away faster and faster shows it in two numbers long before
it faults: the wheel speed climbs towards the firmware's runaway limit
(``wheel_speed_max_mps``, FAULT RUNAWAY when a wheel stays beyond it), and
the loop time climbs towards the period (every encoder count is an
interrupt, so a fast wheel costs CPU time; at the period it is FAULT
OVERRUN). Each is judged as a fraction of its limit: amber from
``AMBER_FRACTION``, red from ``RED_FRACTION``.

One telemetry frame is a poor judge (a parameter set costs one long
iteration, the wheel speed is noisy at low counts), so the level is that of
the median over the last ``WINDOW_S`` of the samples the page takes. Turning
red is said once, in one line; it is said again only after the number fell
back below amber.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass
from typing import Final, Literal

from protocol.messages import Params

Level = Literal["ok", "amber", "red"]

AMBER_FRACTION: Final = 0.70
RED_FRACTION: Final = 0.85
WINDOW_S: Final = 1.0


def level_of(fraction: float) -> Level:
    """``ok``, ``amber`` or ``red`` for a value as a fraction of its limit."""
    if fraction >= RED_FRACTION:
        return "red"
    if fraction >= AMBER_FRACTION:
        return "amber"
    return "ok"


def wheel_speed_limit_mps(applied: Params | None) -> float:
    """The runaway limit the robot echoed, else the spec's default (before its first echo)."""
    return float((applied if applied is not None else Params.defaults()).wheel_speed_max_mps)


@dataclass(frozen=True, slots=True)
class Gauge:
    """One watched number over the last second: its median, its limit, its level."""

    value: float
    limit: float
    level: Level

    @property
    def fraction(self) -> float:
        """``value / limit``."""
        return self.value / self.limit if self.limit > 0 else 0.0


@dataclass(frozen=True, slots=True)
class RunawayReading:
    """What the status line shows, and the lines to log (turning red)."""

    loop: Gauge | None
    speed: Gauge | None
    lines: tuple[str, ...] = ()


class _Median:
    def __init__(self) -> None:
        self._samples: collections.deque[tuple[float, float]] = collections.deque()

    def add(self, now_s: float, value: float) -> float:
        self._samples.append((now_s, value))
        while self._samples and self._samples[0][0] < now_s - WINDOW_S:
            self._samples.popleft()
        ordered = sorted(v for _, v in self._samples)
        return ordered[len(ordered) // 2]

    def clear(self) -> None:
        self._samples.clear()


class RunawayWatch:
    """Judge loop time and wheel speed sample by sample (one thread: the page's update)."""

    def __init__(self) -> None:
        self._loop = _Median()
        self._speed = _Median()
        self._said: dict[str, bool] = {"loop": False, "speed": False}

    def observe(
        self,
        now_s: float,
        *,
        loop_us: float | None,
        period_us: float,
        speed_mps: float | None,
        speed_limit_mps: float | None,
    ) -> RunawayReading:
        """Add one sample of each number (None: not known now) and judge them."""
        loop = None
        if loop_us is not None and period_us > 0:
            median = self._loop.add(now_s, float(loop_us))
            loop = Gauge(median, period_us, level_of(median / period_us))
        else:
            self._loop.clear()
        speed = None
        if speed_mps is not None and speed_limit_mps is not None and speed_limit_mps > 0:
            median = self._speed.add(now_s, abs(float(speed_mps)))
            speed = Gauge(median, speed_limit_mps, level_of(median / speed_limit_mps))
        else:
            self._speed.clear()
        lines: list[str] = []
        if self._turned_red("loop", loop):
            assert loop is not None
            lines.append(
                f"runaway warning: the loop takes {loop.value:.0f} us of its {loop.limit:.0f} us "
                f"({100 * loop.fraction:.0f} % over the last second; FAULT OVERRUN at the "
                "period): the wheels' encoder interrupts grow with their speed"
            )
        if self._turned_red("speed", speed):
            assert speed is not None
            lines.append(
                f"runaway warning: the wheels turn at {speed.value:.2f} m/s, "
                f"{100 * speed.fraction:.0f} % of the robot's runaway limit "
                f"{speed.limit:.2f} m/s (FAULT RUNAWAY beyond it): the robot is rolling away"
            )
        return RunawayReading(loop, speed, tuple(lines))

    def _turned_red(self, key: str, gauge: Gauge | None) -> bool:
        if gauge is None or gauge.level == "ok":
            self._said[key] = False  # said again after it fell back below amber
            return False
        if gauge.level == "red" and not self._said[key]:
            self._said[key] = True
            return True
        return False
