"""Adapting the plot update rate to what the browser keeps up with (pure, no viser).

The server cannot see the browser's frame rate, but it can see how far
behind a connection is: how long ago the oldest update it has not yet taken
off the websocket was queued (a saturated browser stops reading, TCP
backpressure stops viser's sender). ``RateGovernor`` turns that lag into an
update rate with additive increase / multiplicative decrease, the rule TCP
uses for the same problem: back off fast when behind, probe back up slowly.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(slots=True)
class RateGovernor:
    """Update rate in Hz between ``min_hz`` and ``max_hz``, driven by the measured lag.

    Parameters
    ----------
    max_hz, min_hz : float
        Bounds of the rate (the target is the maximum, >= 20 Hz for plots).
    lag_limit_s : float
        A lag above this means the client is falling behind.
    increase_hz : float
        Added per second of good behaviour.
    decrease : float
        Factor applied when behind, at most once per ``hold_s``.
    hold_s : float
        Time between two decreases, so that one slow second does not collapse the rate.

    """

    max_hz: float = 25.0
    min_hz: float = 2.0
    lag_limit_s: float = 0.25
    increase_hz: float = 2.0
    decrease: float = 0.6
    hold_s: float = 0.5
    rate_hz: float = field(init=False)
    _last_decrease_s: float = field(init=False, default=-1e9)
    _last_t_s: float | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        if not 0 < self.min_hz <= self.max_hz:
            msg = f"need 0 < min_hz <= max_hz, got {self.min_hz}, {self.max_hz}"
            raise ValueError(msg)
        self.rate_hz = self.max_hz

    def observe(self, t_s: float, lag_s: float) -> float:
        """Feed the worst client lag at time ``t_s``; return the new rate."""
        dt_s = 0.0 if self._last_t_s is None else max(0.0, t_s - self._last_t_s)
        self._last_t_s = t_s
        if lag_s > self.lag_limit_s:
            if t_s - self._last_decrease_s >= self.hold_s:
                self.rate_hz = max(self.min_hz, self.rate_hz * self.decrease)
                self._last_decrease_s = t_s
        elif lag_s < self.lag_limit_s / 2:
            self.rate_hz = min(self.max_hz, self.rate_hz + self.increase_hz * dt_s)
        return self.rate_hz

    @property
    def period_s(self) -> float:
        """1 / rate."""
        return 1.0 / self.rate_hz
