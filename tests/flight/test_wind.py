"""Dryden turbulence: sample spectra against the MIL-F-8785C formulas (written out here)."""

import numpy as np
import pytest
from scipy.signal import welch

from swarmgen.flight.wind import WindField, dryden_parameters


def _phi_u(omega, s, L):      # MIL-F-8785C longitudinal, one-sided, (m/s)^2 per rad/m
    return s * s * 2 * L / np.pi / (1 + (L * omega) ** 2)


def _phi_vw(omega, s, L):     # lateral / vertical
    return s * s * L / np.pi * (1 + 3 * (L * omega) ** 2) / (1 + (L * omega) ** 2) ** 2


def test_low_altitude_parameters():
    # h = 164.04 ft (50 m), moderate W20 = 30 kt: sigma_w = 3 kt
    sigma, L = dryden_parameters("moderate", 50.0)
    h = 50.0 / 0.3048
    np.testing.assert_allclose(sigma[2], 3.0 * 0.514444, rtol=1e-6)
    np.testing.assert_allclose(sigma[0], sigma[2] / (0.177 + 0.000823 * h) ** 0.4, rtol=1e-9)
    np.testing.assert_allclose(L, [h / (0.177 + 0.000823 * h) ** 1.2 * 0.3048] * 2 + [50.0], rtol=1e-9)


@pytest.mark.parametrize("component", [0, 1, 2])
def test_point_spectrum_matches_dryden(component):
    U, rate, T = 10.0, 20.0, 3000.0
    sigma, L = np.array([1.5, 1.2, 0.8]), np.array([30.0, 20.0, 10.0])
    field = WindField((U, 0.0, 0.0), sigma, L, (-U * T - 10, 10.0), np.random.default_rng(3))
    t = np.arange(0.0, T, 1.0 / rate)
    w = field(t, np.zeros((t.size, 3)))[:, component]
    # wind axes for a mean wind along +x: u = +x, v = +y (left of the wind), w = +z
    f, S = welch(w, fs=rate, nperseg=2 ** 13)
    Om = 2 * np.pi * f / U
    truth = (_phi_u if component == 0 else _phi_vw)(Om, sigma[component], L[component]) * 2 * np.pi / U
    corner = U / (2 * np.pi * L[component])
    # band-averaged sample PSD / formula: +-35 % below the corner (few independent
    # segments there), +-15 % above it
    for lo, hi, tol in ((corner / 4, corner, 0.35), (corner, 4 * corner, 0.15), (4 * corner, 20 * corner, 0.15)):
        band = (f >= lo) & (f < min(hi, 2.0))
        assert band.sum() >= 5
        ratio = S[band].mean() / truth[band].mean()
        assert 1 - tol < ratio < 1 + tol, (lo, hi, ratio)
    assert 0.85 < np.std(w) / sigma[component] < 1.15


def test_frozen_field_is_advected_by_the_mean_wind():
    U = 4.0
    field = WindField((0.0, U, 0.0), np.array([1.0, 1.0, 0.5]), np.array([50.0, 50.0, 20.0]),
                      (-500.0, 100.0), np.random.default_rng(1))
    t = np.linspace(0.0, 60.0, 601)
    up = field(t, np.tile([0.0, 0.0, 50.0], (t.size, 1)))
    down = field(t + 5.0, np.tile([0.0, 20.0, 50.0], (t.size, 1)))    # 20 m downwind, 5 s later
    np.testing.assert_allclose(down, up, atol=1e-12)
    assert np.abs(up - (0.0, U, 0.0)).max() > 0.1


def test_crosswind_correlation_is_exponential():
    # two points across a wind along +x, 25 m apart: correlation exp(-25 / L) of each component
    U, T, rate = 10.0, 5000.0, 2.0
    sigma, L = np.array([1.0, 1.0, 1.0]), np.array([50.0, 50.0, 50.0])
    t = np.arange(0.0, T, 1.0 / rate)
    field = WindField((U, 0.0, 0.0), sigma, L, (-U * T - 10, 10.0), np.random.default_rng(4),
                      eta_range=(-30.0, 30.0))
    a = field(t, np.zeros((t.size, 3))) - (U, 0, 0)
    b = field(t, np.tile([0.0, 25.0, 0.0], (t.size, 1))) - (U, 0, 0)
    for c in range(3):
        r = np.corrcoef(a[:, c], b[:, c])[0, 1]
        assert abs(r - np.exp(-25.0 / 50.0)) < 0.08, (c, r)
