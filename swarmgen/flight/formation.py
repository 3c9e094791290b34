"""Grid formation around the centre, rotating about the vertical axis.

GRID frame: planar, origin at the formation centre, axes (gx, gy) equal to world
(x, y) rotated counter-clockwise by :func:`grid_angle`.  Drone ``i`` sits at row
``i // cols`` and column ``i % cols``; columns run along gx (spacing[0]), rows
along gy (spacing[1]).  The offsets are centred on the centre of the full
rows x cols grid (also when n_drones < rows * cols).
"""

from __future__ import annotations

import math

import numpy as np

from ..config.trajectory import FormationConfig


def grid_shape(n_drones: int, rows: int = 0, cols: int = 0) -> tuple[int, int]:
    """Grid (rows, cols) holding ``n_drones``; 0 means "choose".

    With both 0 the grid is near-square: cols = ceil(sqrt(n)), rows = ceil(n / cols)
    (16 -> 4x4, 12 -> 3x4, 7 -> 3x3, 5 -> 2x3).  With one given, the other is the
    smallest that fits.  Raises ValueError if rows * cols < n_drones.
    """
    if n_drones < 1 or rows < 0 or cols < 0:
        raise ValueError(f"grid_shape: need n_drones >= 1 and rows, cols >= 0, got {n_drones}, {rows}, {cols}")
    if not rows and not cols:
        cols = math.ceil(math.sqrt(n_drones))
    if not rows:
        rows = math.ceil(n_drones / cols)
    if not cols:
        cols = math.ceil(n_drones / rows)
    if rows * cols < n_drones:
        raise ValueError(f"grid_shape: a {rows}x{cols} grid holds fewer than {n_drones} drones")
    return rows, cols


def grid_index(n_drones: int, rows: int, cols: int) -> np.ndarray:
    """(row, col) of each drone: ``(n_drones, 2)`` int64, row = i // cols, col = i % cols."""
    i = np.arange(n_drones, dtype=np.int64)
    return np.stack([i // cols, i % cols], axis=-1)


def grid_offsets(n_drones: int, rows: int, cols: int, spacing) -> np.ndarray:
    """Drone offsets from the centre in the GRID frame.

    gx = (col - (cols - 1) / 2) * spacing[0],  gy = (row - (rows - 1) / 2) * spacing[1].
    A 4x4 grid with spacing (8, 16) gives gx in {-12, -4, 4, 12}, gy in {-24, -8, 8, 24}.

    Returns
    -------
    offsets : (n_drones, 2) float64, metres, grid frame
    """
    rc = grid_index(n_drones, rows, cols).astype(np.float64)
    sx, sy = (float(s) for s in spacing)
    return np.stack([(rc[:, 1] - (cols - 1) / 2.0) * sx, (rc[:, 0] - (rows - 1) / 2.0) * sy], axis=-1)


def grid_angle(t, cfg: FormationConfig) -> np.ndarray:
    """Grid rotation angle (counter-clockwise from world x) at times ``t``.

    angle = radians(rotation_offset + rotation_rate * t).

    Parameters
    ----------
    t : (n,) float64, seconds

    Returns
    -------
    angle : (n,) float64, radians
    """
    t = np.asarray(t, dtype=np.float64)
    return np.deg2rad(cfg.rotation_offset + cfg.rotation_rate * t)


def formation_positions(centre, angle, offsets) -> np.ndarray:
    """Place the grid in the world: centre + Rz(angle) @ (gx, gy, 0).

    Parameters
    ----------
    centre : (n, 3) float64, metres, world
    angle : (n,) float64, radians
    offsets : (n_drones, 2) float64, metres, grid frame

    Returns
    -------
    positions : (n, n_drones, 3) float64, metres, world
    """
    centre = np.asarray(centre, dtype=np.float64)
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    gx, gy = offsets[None, :, 0], offsets[None, :, 1]
    out = np.repeat(centre[:, None, :], offsets.shape[0], axis=1)
    out[..., 0] += c * gx - s * gy
    out[..., 1] += s * gx + c * gy
    return out
