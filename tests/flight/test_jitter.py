import numpy as np

from swarmgen.flight import smooth_bounded_noise


def _noise(t, seed=0, amp=2.0, fmax=0.5, n=8, comps=4):
    return smooth_bounded_noise(t, n, amp, fmax, comps, np.random.default_rng(seed))


def test_bounded_and_uses_the_range():
    t = np.linspace(0.0, 200.0, 20001)
    x = _noise(t)
    assert x.shape == (20001, 8)
    assert np.abs(x).max() <= 2.0
    assert np.abs(x).max() > 1.0  # not trivially tiny


def test_per_series_amplitude():
    t = np.linspace(0.0, 100.0, 5001)
    amp = np.array([0.0, 1.0, 10.0])
    x = smooth_bounded_noise(t, 3, amp, 0.2, 3, np.random.default_rng(1))
    np.testing.assert_array_equal(x[:, 0], 0.0)
    assert np.all(np.abs(x).max(axis=0) <= amp)
    assert np.abs(x[:, 2]).max() > 5.0


def test_series_differ():
    x = _noise(np.linspace(0.0, 50.0, 1001))
    for i in range(8):
        for j in range(i + 1, 8):
            assert np.abs(x[:, i] - x[:, j]).max() > 0.1


def test_smooth():
    dt = 0.01
    t = np.arange(0.0, 100.0, dt)
    x = _noise(t, amp=2.0, fmax=0.5)
    bound = 2 * np.pi * 0.5 * 2.0 * dt
    step = np.abs(np.diff(x, axis=0)).max()
    assert step <= bound
    assert step > 0.05 * bound


def test_subset_equals_slice_of_full():
    t = np.arange(1400) * (30.0 / 1400)
    full = _noise(t, seed=7)
    for s in (slice(0, 1), slice(100, 357), slice(1399, 1400), slice(3, 1000, 7)):
        np.testing.assert_array_equal(_noise(t[s], seed=7), full[s])


def test_seeded():
    t = np.linspace(0.0, 30.0, 300)
    np.testing.assert_array_equal(_noise(t, seed=3), _noise(t, seed=3))
    assert np.abs(_noise(t, seed=3) - _noise(t, seed=4)).max() > 0.1
