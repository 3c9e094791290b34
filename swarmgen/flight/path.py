"""Formation-centre path: the Lissajous figure-8 with altitude oscillation.

WORLD frame: right-handed, x east, y north, z up, metres, ground at z = 0.
The formula is the one in :class:`swarmgen.config.PathConfig`::

    x(t) = A0 sin(2 pi f0 t / period + phase0)
    y(t) = A1 sin(2 pi f1 t / period + phase1)
    z(t) = altitude + altitude_amplitude sin(2 pi t / altitude_period)
"""

from __future__ import annotations

import numpy as np

from ..config.trajectory import PathConfig


def _terms(t, cfg: PathConfig):
    t = np.asarray(t, dtype=np.float64)
    w = 2.0 * np.pi * np.asarray(cfg.freq, dtype=np.float64) / cfg.period   # rad/s, (2,)
    wz = 2.0 * np.pi / cfg.altitude_period
    arg = t[..., None] * w + np.asarray(cfg.phase, dtype=np.float64)          # (n, 2)
    return t, w, wz, arg


def centre_path(t, cfg: PathConfig) -> np.ndarray:
    """Formation-centre position at times ``t``.

    Parameters
    ----------
    t : (n,) float64, seconds
    cfg : PathConfig

    Returns
    -------
    positions : (n, 3) float64, metres, world
    """
    t, _, wz, arg = _terms(t, cfg)
    xy = np.asarray(cfg.amplitude, dtype=np.float64) * np.sin(arg)
    z = cfg.altitude + cfg.altitude_amplitude * np.sin(wz * t)
    return np.concatenate([xy, z[..., None]], axis=-1)


def centre_velocity(t, cfg: PathConfig) -> np.ndarray:
    """Analytic time derivative of :func:`centre_path`.

    Parameters
    ----------
    t : (n,) float64, seconds
    cfg : PathConfig

    Returns
    -------
    velocity : (n, 3) float64, metres/second, world
    """
    t, w, wz, arg = _terms(t, cfg)
    vxy = np.asarray(cfg.amplitude, dtype=np.float64) * w * np.cos(arg)
    vz = cfg.altitude_amplitude * wz * np.cos(wz * t)
    return np.concatenate([vxy, vz[..., None]], axis=-1)


def path_heading(t, cfg: PathConfig) -> np.ndarray:
    """Horizontal heading of the centre velocity, unwrapped along the samples.

    heading = atan2(vy, vx), counter-clockwise from +x (east); consecutive samples
    differ by less than pi (``np.unwrap``), so the result is continuous when ``t``
    is an increasing, finely enough sampled sequence.  Unwrapping depends on every
    earlier sample: evaluate it on the full time grid and slice afterwards.

    Parameters
    ----------
    t : (n,) float64, seconds, increasing
    cfg : PathConfig

    Returns
    -------
    heading : (n,) float64, radians
    """
    v = centre_velocity(t, cfg)
    return np.unwrap(np.arctan2(v[..., 1], v[..., 0]))
