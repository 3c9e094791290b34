"""Mean wind plus Dryden turbulence as a frozen field advected by the mean wind.

MIL-F-8785C Dryden spatial spectra (one-sided, Omega in rad/m, each integrating to
sigma^2 over Omega in [0, inf)):

    Phi_u(Omega) = sigma_u^2 (2 L_u / pi) / (1 + (L_u Omega)^2)
    Phi_v(Omega) = sigma_v^2 (L_v / pi) (1 + 3 (L_v Omega)^2) / (1 + (L_v Omega)^2)^2
    Phi_w(Omega) = sigma_w^2 (L_w / pi) (1 + 3 (L_w Omega)^2) / (1 + (L_w Omega)^2)^2

u is along the mean wind, v horizontal across it (left of it), w completes the
right-handed triad (up for a horizontal wind).  Low-altitude parameters
(:func:`dryden_parameters`, h in feet, 10 <= h <= 1000): L_w = h, L_u = L_v =
h / (0.177 + 0.000823 h)^1.2, sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w /
(0.177 + 0.000823 h)^0.4, W20 the wind at 20 ft (15 / 30 / 45 kt for light /
moderate / severe).

Frozen field (Taylor's hypothesis): the gust is a function of the along-wind air
coordinate xi = e . x - U t (e the mean-wind direction, U its speed), sampled on a
uniform grid by spectral synthesis (independent Gaussian Fourier coefficients of
variance Phi(Omega_k) dOmega) and interpolated linearly.  Drones at different
along-wind positions therefore feel the same gusts delayed by their separation / U,
and at a fixed point the temporal one-sided PSD is S(f) = Phi(2 pi f / U) 2 pi / U.
Not modelled: decorrelation ACROSS the wind (drones side by side across the wind
feel identical gusts), discrete gusts, wind shear.
"""

from __future__ import annotations

import numpy as np

from ..config.trajectory import TURBULENCE, WindConfig

FT = 0.3048
KNOT = 0.514444


def dryden_parameters(turbulence: str, altitude: float) -> tuple[np.ndarray, np.ndarray]:
    """MIL-F-8785C low-altitude (sigma (3,) m/s, L (3,) m) for components (u, v, w).

    turbulence : name in ``TURBULENCE`` ; altitude : metres (clamped to 10..1000 ft).
    """
    h = float(np.clip(altitude / FT, 10.0, 1000.0))
    sw = 0.1 * TURBULENCE[turbulence] * KNOT
    d = 0.177 + 0.000823 * h
    su = sw / d ** 0.4
    Lu = h / d ** 1.2 * FT
    return np.array([su, su, sw]), np.array([Lu, Lu, h * FT])


def dryden_psd(omega, sigma: float, length: float, longitudinal: bool) -> np.ndarray:
    """One-sided Dryden spatial PSD (module docstring), (m/s)^2 / (rad/m)."""
    x = length * np.asarray(omega, np.float64)
    if longitudinal:
        return sigma ** 2 * 2.0 * length / np.pi / (1.0 + x * x)
    return sigma ** 2 * length / np.pi * (1.0 + 3.0 * x * x) / (1.0 + x * x) ** 2


def wind_axes(mean) -> np.ndarray:
    """(3, 3) columns (e_u, e_v, e_w): along the wind, horizontal left of it, e_u x e_v."""
    m = np.asarray(mean, np.float64)
    eu = m / np.linalg.norm(m)
    ev = np.cross([0.0, 0.0, 1.0], eu)
    if np.linalg.norm(ev) < 1e-9:        # vertical mean wind: any horizontal lateral axis
        ev = np.array([0.0, 1.0, 0.0])
    ev /= np.linalg.norm(ev)
    return np.stack([eu, ev, np.cross(eu, ev)], -1)


class WindField:
    """Seeded wind velocity, world frame, at any (t, x).

    Parameters
    ----------
    mean : (3,) m/s, world
    sigma, length : (3,) m/s and m for (u, v, w); sigma all 0 = steady wind
    xi_range : (lo, hi) metres, the along-wind air coordinates that will be asked for
    rng : np.random.Generator (consumed only when there is turbulence)
    step : grid spacing in metres (default min(L) / 40, at most 0.5 m)
    """

    def __init__(self, mean, sigma, length, xi_range, rng: np.random.Generator, step: float | None = None):
        self.mean = np.asarray(mean, np.float64)
        self.sigma = np.asarray(sigma, np.float64)
        self.length = np.asarray(length, np.float64)
        self.turbulent = bool(np.any(self.sigma > 0))
        if not self.turbulent:
            return
        self.speed = float(np.linalg.norm(self.mean))
        self.axes = wind_axes(self.mean)
        self.step = float(step or min(0.5, self.length.min() / 40.0))
        lo, hi = xi_range
        span = (hi - lo) + 8.0 * self.length.max()     # margin: the synthesised field is periodic
        n = int(2 ** np.ceil(np.log2(max(span / self.step, 16))))
        self.origin = lo - 4.0 * self.length.max()
        d_omega = 2.0 * np.pi / (n * self.step)
        omega = np.arange(n // 2 + 1) * d_omega
        comps = []
        for c in range(3):
            phi = dryden_psd(omega, self.sigma[c], self.length[c], longitudinal=(c == 0))
            a, b = rng.standard_normal((2, omega.size))
            coef = 0.5 * n * np.sqrt(phi * d_omega) * (a - 1j * b)
            coef[0] = 0.0
            coef[-1] = 0.0
            comps.append(np.fft.irfft(coef, n=n))
        self.grid = np.stack(comps, -1)                  # (n, 3) gust along (u, v, w)

    def gust_axes(self, xi) -> np.ndarray:
        """Gust components (u, v, w), (..., 3) m/s, at air coordinates ``xi`` (...) m."""
        s = (np.asarray(xi, np.float64) - self.origin) / self.step
        i = np.clip(np.floor(s).astype(np.int64), 0, self.grid.shape[0] - 2)
        f = (s - i)[..., None]
        return self.grid[i] * (1.0 - f) + self.grid[i + 1] * f

    def __call__(self, t, x) -> np.ndarray:
        """Wind velocity (..., 3) m/s, world, at times ``t`` (broadcast) and points ``x`` (..., 3) m."""
        x = np.asarray(x, np.float64)
        if not self.turbulent:
            return np.broadcast_to(self.mean, x.shape).copy()
        xi = x @ self.axes[:, 0] - self.speed * np.asarray(t, np.float64)
        return self.mean + self.gust_axes(xi) @ self.axes.T


def wind_field(cfg: WindConfig, altitude: float, extent: float, duration: float,
               rng: np.random.Generator) -> WindField:
    """The configured wind for a flight within ``extent`` metres of the origin lasting
    ``duration`` s at mean altitude ``altitude`` m (sets the Dryden scales)."""
    if cfg.turbulence == "none":
        return WindField(cfg.mean, np.zeros(3), np.ones(3), (0.0, 1.0), rng)
    sigma, length = dryden_parameters(cfg.turbulence, altitude)
    U = float(np.linalg.norm(cfg.mean))
    return WindField(cfg.mean, sigma, length, (-extent - U * duration, extent), rng)
