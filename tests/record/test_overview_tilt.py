"""Which tilt the overview's numbers use: the simulator's truth when the recording has it."""

from __future__ import annotations

from groundstation.record.overview import TILT_FROM_ESTIMATE, TILT_FROM_TRUTH, OverviewBuilder

FRAME_NS = 2_000_000  # 500 Hz


def run(*, with_truth: bool) -> OverviewBuilder:
    """Armed 6 s: the estimate sits at 1.5 deg (a biased filter), the truth at 0.2 deg."""
    b = OverviewBuilder()
    b.telemetry(0, 5.0, 0.0, 0.0, "ready")
    for k in range(1, 3000):
        t = k * FRAME_NS
        b.telemetry(t, 1.5, 0.0, 0.0, "armed")
        if with_truth and k % 5 == 0:
            b.truth(t, 0.2 if k > 250 else 4.0)
    return b


def test_the_truth_is_the_tilt_when_the_recording_has_it() -> None:
    summary = run(with_truth=True).build().summary
    assert summary.tilt_source == TILT_FROM_TRUTH
    (release,) = summary.releases
    assert release.settled
    assert release.settling_time_s is not None
    assert abs(release.settling_time_s - 0.5) < 0.02  # truth in band from frame 255 on
    assert release.max_tilt_deg == 4.0
    assert release.max_tilt_steady_deg == 0.2


def test_without_truth_the_estimate_is_the_tilt() -> None:
    summary = run(with_truth=False).build().summary
    assert summary.tilt_source == TILT_FROM_ESTIMATE
    (release,) = summary.releases
    assert not release.settled  # 1.5 deg is out of the 1 deg band
    assert release.max_tilt_deg == 1.5
    assert release.max_tilt_steady_deg == 1.5
