"""One view under every condition of a scene (for ``swarmgen plot conditions`` and docs).

Each condition's view is rendered by the render job's own shard function
(:func:`.render.render_shard_data` on a one-frame shard), so it is exactly what a
dataset rendered under that condition stores for that frame and drone; the scene's
geometry is built once and re-lit per condition (``scene.lighting.relight``).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from ..config import DatasetConfig, SwarmgenError
from .render import close_renderers, render_shard_data


def condition_views(cfg: DatasetConfig, frame: int, drone: int,
                    names: list[str] | None = None) -> list[tuple[str, np.ndarray, dict]]:
    """``[(condition name, rgb (H, W, 3) uint8, condition attrs), ...]`` of view
    (``frame``, ``drone``) of ``cfg`` under each condition in ``names`` (default: every
    condition of the scene's table, in table order).  The config's own overrides
    (visibility, sun position) are dropped: each condition as the table defines it."""
    traj = cfg.trajectory
    if not 0 <= frame < traj.frames:
        raise SwarmgenError(f"--frame {frame}: the flight has frames 0..{traj.frames - 1}")
    if not 0 <= drone < traj.drones:
        raise SwarmgenError(f"--drone {drone}: the flight has drones 0..{traj.drones - 1}")
    table = cfg.scene.condition_table()
    names = list(table) if names is None else names
    out = []
    try:
        for name in names:
            scene = dataclasses.replace(cfg.scene, condition=name, visibility=None, sun_azimuth=None,
                                        sun_elevation=None)
            one = dataclasses.replace(cfg, scene=scene,
                                      render=dataclasses.replace(cfg.render, frames_per_shard=1))
            data = render_shard_data(one, frame)
            out.append((name, data.rgb[0, drone], json.loads(data.attrs["condition"])))
    finally:
        close_renderers()
    return out
