"""Smooth, bounded, seeded random perturbations (sums of sinusoids)."""

from __future__ import annotations

import numpy as np


def smooth_bounded_noise(t, n_series: int, amplitude, max_frequency: float, components: int,
                         rng: np.random.Generator) -> np.ndarray:
    """Independent smooth random signals, |value| <= amplitude for every t.

    Each series is ``sum_k w_k sin(2 pi f_k t + phi_k) / sum_k |w_k| * amplitude`` with,
    drawn once from ``rng`` in this order: frequencies f in (0, max_frequency] Hz,
    phases phi in [0, 2 pi), weights w in (0, 1]; each an ``(n_series, components)``
    array.  The draws do not depend on ``t``, and the value at a time depends only on
    that time, so evaluating a subset of times equals slicing the full evaluation.
    The time derivative is bounded by 2 pi max_frequency amplitude.

    Parameters
    ----------
    t : (n_frames,) float64, seconds
    n_series : int
    amplitude : float or (n_series,) float64, output units
    max_frequency : float, Hz, > 0
    components : int, >= 1
    rng : np.random.Generator, advanced by 3 * n_series * components doubles

    Returns
    -------
    values : (n_frames, n_series) float64
    """
    shape = (n_series, components)
    freq = max_frequency * (1.0 - rng.random(shape))
    phase = 2.0 * np.pi * rng.random(shape)
    weight = 1.0 - rng.random(shape)
    weight = weight / np.abs(weight).sum(axis=-1, keepdims=True)
    t = np.asarray(t, dtype=np.float64)
    waves = weight * np.sin(2.0 * np.pi * freq * t[:, None, None] + phase)   # (n_frames, n_series, components)
    unit = np.clip(waves.sum(axis=-1), -1.0, 1.0)   # guard the bound against rounding
    return unit * np.broadcast_to(np.asarray(amplitude, dtype=np.float64), (n_series,))
