import numpy as np
import pytest

from groundstation.ui.decimate import minmax_envelope


def test_short_input_is_returned_unchanged():
    x = np.arange(10.0)
    d = minmax_envelope(x, (x * 2,), 100)
    np.testing.assert_array_equal(d.x, x)
    np.testing.assert_array_equal(d.ys[0], x * 2)
    assert d.bucket_size == 1


@pytest.mark.parametrize("n", [401, 1000, 4999, 5000, 12345])
@pytest.mark.parametrize("max_points", [2, 3, 50, 400, 401])
@pytest.mark.parametrize("first_index", [0, 1, 7, 123456])
def test_never_more_points_than_pixels(n, max_points, first_index):
    x = np.linspace(0.0, 10.0, n)
    rng = np.random.default_rng(n)
    y = rng.normal(size=n)
    d = minmax_envelope(x, (y, -y), max_points, first_index=first_index)
    if n <= max_points:
        assert d.x.size == n
    else:
        assert d.x.size <= max_points
    assert all(s.size == d.x.size for s in d.ys)
    # The envelope keeps the global extremes and the window's ends.
    assert d.ys[0].max() == y.max()
    assert d.ys[0].min() == y.min()
    assert d.x[0] == x[0]
    assert d.x[-1] == x[-1]
    assert np.all(np.diff(d.x) >= 0)


def test_a_single_spike_survives():
    n = 5000
    x = np.arange(n) / 500.0
    y = np.zeros(n)
    y[3141] = 7.5
    d = minmax_envelope(x, (y,), 400)
    assert d.ys[0].max() == 7.5
    i = int(np.argmax(d.ys[0]))
    # The spike is placed within its own bucket's time span.
    assert d.x[i - 1] <= x[3141] <= d.x[i + 1] if 0 < i < d.x.size - 1 else True


def test_extremes_are_in_time_order_per_series():
    # A falling ramp then a rising ramp: in the first half max comes before min.
    n = 1000
    x = np.arange(n, dtype=float)
    falling = -x
    rising = x.copy()
    d = minmax_envelope(x, (falling, rising), 100)
    f, r = d.ys
    assert np.all(f[0::2] >= f[1::2])  # (max, min) per bucket
    assert np.all(r[0::2] <= r[1::2])  # (min, max) per bucket


def test_buckets_do_not_move_when_the_window_slides():
    rng = np.random.default_rng(1)
    total = rng.normal(size=6000)
    t = np.arange(6000) / 500.0
    w = 5000

    def interior_buckets(start):
        d = minmax_envelope(
            t[start : start + w], (total[start : start + w],), 400, first_index=start
        )
        pairs = zip(d.x[0::2], d.x[1::2], d.ys[0][0::2], d.ys[0][1::2], strict=True)
        return d.bucket_size, set(list(pairs)[1:-1])

    size_a, a = interior_buckets(100)
    size_b, b = interior_buckets(103)
    assert size_a == size_b
    # Every complete bucket both windows hold is the very same (x, y) pair.
    assert len(a & b) >= len(a) - 1


def test_nan_buckets_stay_nan_without_warnings():
    n = 2000
    x = np.arange(n, dtype=float)
    y = np.full(n, np.nan)
    y[:500] = 1.0
    d = minmax_envelope(x, (y,), 100)
    assert np.isnan(d.ys[0][-1])
    assert np.nanmax(d.ys[0]) == 1.0


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="max_points"):
        minmax_envelope([0.0, 1.0], ([0.0, 1.0],), 1)
    with pytest.raises(ValueError, match="shape"):
        minmax_envelope([0.0, 1.0, 2.0], ([0.0, 1.0],), 10)


def test_cost_of_a_full_window_is_small():
    import time

    n = 5000
    x = np.arange(n) / 500.0
    ys = tuple(np.sin(x * k) for k in range(1, 4))
    t0 = time.perf_counter()
    for _ in range(50):
        minmax_envelope(x, ys, 400, first_index=17)
    per_call_ms = (time.perf_counter() - t0) / 50 * 1e3
    # 4 plots at 20 Hz must stay a small fraction of a core.
    assert per_call_ms < 5.0
