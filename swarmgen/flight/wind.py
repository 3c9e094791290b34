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

Frozen field (Taylor's hypothesis): the gust is a function of the horizontal air
coordinates xi = e . x - U t along the mean wind (e its direction, U its speed) and
eta across it, synthesised on a grid (independent Gaussian Fourier coefficients, see
:class:`WindField`) and interpolated bilinearly.  A drone downwind of another feels
the same gust delayed by their separation / U; drones side by side across the wind
feel gusts correlated as exp(-|d eta| / L); at a fixed point the temporal one-sided
PSD is S(f) = Phi(2 pi f / U) 2 pi / U.  The turbulence does not vary with height
within the formation.

Discrete gusts (:class:`DiscreteGusts`, ``WindConfig.gusts``): MIL-F-8785C's
"1-cosine" shape, v(s) = v_m / 2 (1 - cos(pi s / d_m)) for 0 <= s <= 2 d_m, else 0
(the spec's rise over d_m followed by its mirror image), per component (u, v, w) with
its own v_m and d_m; s = U (t - t_k) - e_u . x is the distance the gust front, which
crosses the plane e_u . x = 0 at the seeded time t_k, has travelled past the point x:
frozen in the air and advected by the mean wind like the turbulence, so a drone
d metres downwind of another meets the same gust d / U later.

Wind shear (``WindConfig.shear``): the horizontal mean wind at height z (above the
datum) is ``mean`` times f(z), f = ln(z / z0) / ln(z_ref / z0) (``log``, MIL-F-8785C
low altitude; f = 0 below z0) or (z / z_ref)^alpha (``power``); the turbulence and
the gusts are advected by the mean wind at the flight's mean altitude.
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


class _Grid:
    """One gust component on a periodic (eta, xi) grid, bilinear interpolation."""

    def __init__(self, values, origin, steps):
        self.values, self.origin, self.steps = values, origin, steps

    def __call__(self, eta, xi):
        idx = []
        for c, n in zip((eta, xi), self.values.shape):
            s = (c - self.origin[len(idx)]) / self.steps[len(idx)]
            i = np.clip(np.floor(s).astype(np.int64), 0, n - 2)
            idx.append((i, s - i))
        (i0, f0), (i1, f1) = idx
        v = self.values
        out = ((v[i0, i1] * (1 - f1) + v[i0, i1 + 1] * f1) * (1 - f0)
               + (v[i0 + 1, i1] * (1 - f1) + v[i0 + 1, i1 + 1] * f1) * f0)
        return out


class WindField:
    """Seeded wind velocity, world frame, at any (t, x).

    Each gust component c is a frozen field of the horizontal air coordinates
    xi = e_u . x - U t (along the wind) and eta = e_v . x (across it), constant in
    height, synthesised on a periodic grid with the two-sided 2-D spectrum
    S(Omega_xi, Omega_eta) = Phi_c(|Omega_xi|) / 2 * g(Omega_eta),
    g(Omega) = (L_c / pi) / (1 + (L_c Omega)^2) (normalised on the grid):
    along the wind the one-sided spectrum is exactly the Dryden Phi_c, across it the
    correlation is exp(-|d eta| / L_c) (a modelling choice: MIL-F-8785C gives 1-D
    spectra only).  Grid steps: L_c / 40 along (``step`` overrides), L_c / 8 across;
    periods: the requested ranges plus 4 L_c.

    Parameters
    ----------
    mean : (3,) m/s, world
    sigma, length : (3,) m/s and m for (u, v, w); sigma all 0 = steady wind
    xi_range, eta_range : (lo, hi) metres, the air coordinates that will be asked for
    rng : np.random.Generator (consumed only when there is turbulence)
    step : along-wind grid spacing in metres for every component (optional)
    """

    def __init__(self, mean, sigma, length, xi_range, rng: np.random.Generator, step: float | None = None,
                 eta_range=(-1.0, 1.0)):
        self.mean = np.asarray(mean, np.float64)
        self.sigma = np.asarray(sigma, np.float64)
        self.length = np.asarray(length, np.float64)
        self.turbulent = bool(np.any(self.sigma > 0))
        if not self.turbulent:
            return
        self.speed = float(np.linalg.norm(self.mean))
        self.axes = wind_axes(self.mean)
        self.grids = []
        for c in range(3):
            L = float(self.length[c])
            d1 = float(step or L / 40.0)
            d2 = L / 8.0
            n1 = _pow2((xi_range[1] - xi_range[0] + 4.0 * L) / d1)          # margin: the field is periodic
            n2 = _pow2((eta_range[1] - eta_range[0] + 4.0 * L) / d2)
            w1 = np.arange(n1 // 2 + 1) * (2.0 * np.pi / (n1 * d1))
            w2 = np.fft.fftfreq(n2, d2) * 2.0 * np.pi
            g = (L / np.pi) / (1.0 + (L * w2) ** 2)
            g /= g.sum()                                   # sum_k g dOmega_eta = 1 on the grid
            phi = dryden_psd(w1, self.sigma[c], L, longitudinal=(c == 0)) * (2.0 * np.pi / (n1 * d1))
            a, b = rng.standard_normal((2, n2, w1.size))
            coef = 0.5 * n1 * n2 * np.sqrt(g[:, None] * phi[None, :]) * (a - 1j * b)
            coef[:, 0] = 0.0
            coef[:, -1] = 0.0
            values = np.fft.irfft2(coef, s=(n2, n1))
            self.grids.append(_Grid(values, (eta_range[0] - 2.0 * L, xi_range[0] - 2.0 * L), (d2, d1)))

    def gust_axes(self, xi, eta=0.0) -> np.ndarray:
        """Gust components (u, v, w), (..., 3) m/s, at air coordinates ``xi``, ``eta`` (...) m."""
        xi, eta = np.broadcast_arrays(np.asarray(xi, np.float64), np.asarray(eta, np.float64))
        return np.stack([g(eta, xi) for g in self.grids], -1)

    #: optional extras set by :func:`wind_field`: discrete gusts and a height profile
    gusts = None
    profile = None

    def __call__(self, t, x) -> np.ndarray:
        """Wind velocity (..., 3) m/s, world, at times ``t`` (broadcast) and points ``x`` (..., 3) m."""
        x = np.asarray(x, np.float64)
        if self.profile is None and self.gusts is None:
            if not self.turbulent:
                return np.broadcast_to(self.mean, x.shape).copy()
            xi = x @ self.axes[:, 0] - self.speed * np.asarray(t, np.float64)
            return self.mean + self.gust_axes(xi, x @ self.axes[:, 1]) @ self.axes.T
        out = self.profile(x[..., 2]) if self.profile is not None else np.broadcast_to(self.mean, x.shape).copy()
        if self.turbulent:
            xi = x @ self.axes[:, 0] - self.speed * np.asarray(t, np.float64)
            out = out + self.gust_axes(xi, x @ self.axes[:, 1]) @ self.axes.T
        if self.gusts is not None:
            out = out + self.gusts(t, x)
        return out


def one_minus_cosine(s, amplitude: float, length: float) -> np.ndarray:
    """MIL-F-8785C 1-cosine gust at distances ``s`` (...) m past its front: v_m / 2
    (1 - cos(pi s / d_m)) on [0, 2 d_m], 0 elsewhere (m/s)."""
    s = np.asarray(s, np.float64)
    inside = (s >= 0.0) & (s <= 2.0 * length)
    return np.where(inside, 0.5 * amplitude * (1.0 - np.cos(np.pi * s / length)), 0.0)


class DiscreteGusts:
    """A train of 1-cosine gusts frozen in the air (module docstring).

    onsets : (G,) s, times the fronts cross e_u . x = 0 ; amplitude, length : (3,) m/s
    and m for (u, v, w) ; mean : (3,) m/s, the advecting wind (world)
    """

    def __init__(self, onsets, amplitude, length, mean):
        self.onsets = np.asarray(onsets, np.float64)
        self.amplitude = np.asarray(amplitude, np.float64)
        self.length = np.asarray(length, np.float64)
        self.axes = wind_axes(mean)
        self.speed = float(np.linalg.norm(mean))

    def components(self, t, x) -> np.ndarray:
        """(u, v, w) (..., 3) m/s at times ``t`` (broadcast) and points ``x`` (..., 3) m."""
        x = np.asarray(x, np.float64)
        along = x @ self.axes[:, 0]
        t = np.broadcast_to(np.asarray(t, np.float64), along.shape)
        s = self.speed * (t[..., None] - self.onsets) - along[..., None]        # (..., G)
        return np.stack([one_minus_cosine(s, a, d).sum(-1) for a, d in zip(self.amplitude, self.length)], -1)

    def __call__(self, t, x) -> np.ndarray:
        """Gust velocity (..., 3) m/s, world."""
        return self.components(t, x) @ self.axes.T


def shear_factor(cfg: WindConfig, z) -> np.ndarray:
    """f(z) of the height profile (module docstring) at heights ``z`` (...) m; 1 for ``none``."""
    z = np.asarray(z, np.float64)
    if cfg.shear == "log":
        return np.log(np.maximum(z, cfg.roughness) / cfg.roughness) / np.log(cfg.shear_height / cfg.roughness)
    if cfg.shear == "power":
        return (np.maximum(z, 0.0) / cfg.shear_height) ** cfg.shear_exponent
    return np.ones_like(z)


def mean_wind(cfg: WindConfig, z=None) -> np.ndarray:
    """Mean wind (..., 3) m/s at heights ``z`` (...) m: ``cfg.mean`` with its horizontal
    part scaled by :func:`shear_factor`; exactly ``cfg.mean`` without shear or z."""
    m = np.asarray(cfg.mean, np.float64)
    if cfg.shear == "none" or z is None:
        return m if z is None else np.broadcast_to(m, np.shape(z) + (3,)).copy()
    f = shear_factor(cfg, z)[..., None]
    return np.concatenate([m[:2] * f, np.broadcast_to(m[2:], f.shape)], -1)


def _pow2(n: float) -> int:
    return int(2 ** np.ceil(np.log2(max(n, 8.0))))


def wind_field(cfg: WindConfig, altitude: float, extent: float, duration: float,
               rng: np.random.Generator) -> WindField:
    """The configured wind for a flight within ``extent`` metres of the origin lasting
    ``duration`` s at mean altitude ``altitude`` m (sets the Dryden scales and, with
    shear, the advecting wind).  Draws: the turbulence's, then the gusts' onsets
    (uniform over [0, duration], sorted)."""
    mean = mean_wind(cfg, altitude) if cfg.shear != "none" else cfg.mean
    if cfg.turbulence == "none":
        field = WindField(mean, np.zeros(3), np.ones(3), (0.0, 1.0), rng)
    else:
        sigma, length = dryden_parameters(cfg.turbulence, altitude)
        U = float(np.linalg.norm(mean))
        field = WindField(mean, sigma, length, (-extent - U * duration, extent), rng,
                          eta_range=(-extent, extent))
    if cfg.gusts:
        field.gusts = DiscreteGusts(np.sort(rng.uniform(0.0, duration, cfg.gusts)), cfg.gust_amplitude,
                                    cfg.gust_length, mean)
    if cfg.shear != "none":
        field.profile = lambda z: mean_wind(cfg, z)
    return field
