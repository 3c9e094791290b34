import numpy as np

from swarmgen.config import PathConfig
from swarmgen.flight import centre_path, centre_velocity, path_heading


def test_xy_frequency_ratio_is_one_to_two():
    cfg = PathConfig()
    t = np.linspace(0.0, cfg.period, 512, endpoint=False)
    p = centre_path(t, cfg)
    assert p.shape == (512, 3)
    peak = lambda s: int(np.argmax(np.abs(np.fft.rfft(s - s.mean()))))
    assert peak(p[:, 0]) == 1 and peak(p[:, 1]) == 2


def test_path_spans_amplitude_and_altitude():
    cfg = PathConfig(amplitude=(100.0, 60.0))
    t = np.linspace(0.0, cfg.period, 30001)
    p = centre_path(t, cfg)
    np.testing.assert_allclose(p[:, 0].max(), 100.0, atol=1e-3)
    np.testing.assert_allclose(p[:, 0].min(), -100.0, atol=1e-3)
    np.testing.assert_allclose([p[:, 1].min(), p[:, 1].max()], [-60.0, 60.0], atol=1e-3)
    # the full altitude oscillation is covered over one period
    np.testing.assert_allclose([p[:, 2].min(), p[:, 2].max()], [40.0, 60.0], atol=1e-3)
    np.testing.assert_allclose(p[0], [0.0, 0.0, 50.0], atol=1e-12)


def test_velocity_matches_finite_difference():
    cfg = PathConfig(phase=(0.3, -1.1), altitude_period=17.0)
    t = np.linspace(0.0, 40.0, 801)
    h = 1e-5
    fd = (centre_path(t + h, cfg) - centre_path(t - h, cfg)) / (2 * h)
    v = centre_velocity(t, cfg)
    np.testing.assert_allclose(v, fd, atol=1e-6)
    assert np.abs(v[:, :2]).max() > 10.0  # the figure-8 moves fast


def test_heading_is_continuous_tangent():
    cfg = PathConfig()
    t = np.linspace(0.0, 2 * cfg.period, 2001)
    h = path_heading(t, cfg)
    v = centre_velocity(t, cfg)
    np.testing.assert_allclose(np.cos(h), v[:, 0] / np.hypot(v[:, 0], v[:, 1]), atol=1e-12)
    np.testing.assert_allclose(np.sin(h), v[:, 1] / np.hypot(v[:, 0], v[:, 1]), atol=1e-12)
    assert np.abs(np.diff(h)).max() < 0.2
    np.testing.assert_allclose(np.rad2deg(h[0]), np.rad2deg(np.arctan2(2.0, 1.0)), atol=1e-9)
