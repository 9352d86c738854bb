import pytest

from groundstation.ui.rate import RateGovernor


def test_starts_at_the_maximum_and_stays_there_without_lag():
    g = RateGovernor(max_hz=25.0)
    for i in range(100):
        assert g.observe(i * 0.04, 0.0) == 25.0


def test_backs_off_when_behind_and_recovers_slowly():
    g = RateGovernor(max_hz=25.0, min_hz=2.0, hold_s=0.5, decrease=0.5, increase_hz=2.0)
    t = 0.0
    rates = []
    for _ in range(50):  # 2 s of a client 1 s behind
        t += 0.04
        rates.append(g.observe(t, 1.0))
    assert rates[0] == 12.5
    assert min(rates) >= 2.0
    assert rates[-1] < 5.0
    low = rates[-1]
    for _ in range(25):  # 1 s caught up
        t += 0.04
        g.observe(t, 0.0)
    assert g.rate_hz == pytest.approx(low + 2.0, abs=0.1)
    for _ in range(500):
        t += 0.04
        g.observe(t, 0.0)
    assert g.rate_hz == 25.0


def test_never_below_the_minimum():
    g = RateGovernor(min_hz=3.0, hold_s=0.0)
    for i in range(100):
        g.observe(i * 0.1, 10.0)
    assert g.rate_hz == 3.0
    assert g.period_s == pytest.approx(1 / 3.0)


def test_bad_bounds_are_refused():
    with pytest.raises(ValueError, match="min_hz"):
        RateGovernor(max_hz=1.0, min_hz=5.0)
