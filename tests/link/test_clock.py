"""The envelope clock fit on synthetic timestamps with a known offset, drift and delays."""

from __future__ import annotations

import numpy as np
import pytest

from groundstation.link.clock import ClockFit, fit_envelope


def synthetic(
    drift_ppm: float, *, seconds: float = 20.0, rate_hz: float = 500.0, seed: int = 1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    robot_s = np.arange(0.0, seconds, 1.0 / rate_hz)
    floor_s = 0.0002
    delay_s = floor_s + rng.exponential(0.0008, robot_s.size)
    # Queueing bursts: every 2 s, 50 frames wait up to 30 ms more (they only add delay).
    for start in range(0, robot_s.size, 1000):
        delay_s[start : start + 50] += np.linspace(0.03, 0.0, 50)
    station_s = 1234.5 + robot_s * (1 + drift_ppm * 1e-6) + delay_s
    return robot_s, station_s, delay_s - floor_s


@pytest.mark.parametrize("drift_ppm", [-5000.0, -40.0, 0.0, 300.0, 5000.0])
def test_fit_recovers_drift_and_the_delay_above_the_floor(drift_ppm: float) -> None:
    robot_s, station_s, excess_s = synthetic(drift_ppm)
    mapping = fit_envelope(robot_s, station_s, bucket_s=0.25)
    assert mapping.drift * 1e6 == pytest.approx(drift_ppm, abs=5.0)
    latency_s = station_s - mapping.to_station_s(robot_s)
    assert latency_s.min() == pytest.approx(0.0, abs=1e-9)  # lowered onto the fastest frame
    # The per-frame delay above the floor is recovered to within ~0.1 ms.
    assert np.max(np.abs(latency_s - excess_s)) < 1.5e-4
    p50 = np.percentile(latency_s, 50) * 1e3
    assert p50 == pytest.approx(np.percentile(excess_s, 50) * 1e3, abs=0.1)


def test_running_fit_uses_the_window_and_resets() -> None:
    robot_s, station_s, _ = synthetic(200.0, seconds=30.0)
    fit = ClockFit(window_s=10.0, bucket_s=0.25)
    for r, s in zip(robot_s, station_s, strict=True):
        fit.add(float(r), float(s))
    mapping = fit.refit()
    assert mapping.points in (40, 41)  # 10 s of 0.25 s buckets (+ the edge)
    assert mapping.drift * 1e6 == pytest.approx(200.0, abs=10.0)
    recent = fit.latencies_s(float(station_s[-1]) - 1.0)
    assert 450 < recent.size <= 501
    fit.reset()
    assert fit.mapping().points == 0
    assert fit.latencies_s(0.0).size == 0


def test_few_points_give_the_minimum_offset_and_no_drift() -> None:
    robot_s = np.array([0.0, 0.1, 0.2])
    station_s = np.array([10.003, 10.101, 10.205])
    mapping = fit_envelope(robot_s, station_s, bucket_s=0.25)
    assert mapping.drift == 0.0
    assert mapping.offset_s == pytest.approx(10.001)
