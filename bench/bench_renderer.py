"""The MuJoCo renderer with the switches only benchmarks need.

:class:`BenchMujocoRenderer` is the product :class:`~swarmgen.render.mujoco_backend.MujocoRenderer`
plus three attributes that change how a view is computed, never what it holds:

* ``overlap`` (default True, the product's way): both GL passes are submitted before
  either is read back; False draws and reads them in turn.
* ``fast_decode`` (default True, the product's way): decode straight into the output
  arrays (``_decode_into``); False decodes the plain way (``_decode``: ``decode_ids``
  then ``make_view``) and copies, the "optimisations off" rows of ``bench/render.py``.
* ``stages``: when set to a list (``bench/render_profile.py``), each view runs its steps
  one at a time, each waited for (``mjr_finish``), and appends ``(step, perf_counter())``
  after each (``start``, ``update``, ``cull``, then ``{rgb,seg}_{submit,raster,read}``).

With the defaults a view is the product's, call for call; tests/render/test_culling.py
and test_decode_into.py check that the other settings give the same arrays.
"""

from __future__ import annotations

from time import perf_counter

import numpy as np

from swarmgen.render.gl import configure
from swarmgen.render.mujoco_backend import MujocoRenderer

STEPS = ("update", "cull", "rgb_submit", "rgb_raster", "rgb_read", "seg_submit", "seg_raster", "seg_read")


class BenchMujocoRenderer(MujocoRenderer):
    """:class:`MujocoRenderer` with ``overlap``, ``fast_decode`` and ``stages`` (module doc)."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.overlap = True
        self.fast_decode = True
        self.stages: list | None = None

    def draw(self, world_from_camera: np.ndarray, time: float = 0.0) -> None:
        clock = self.stages
        if clock is None and self.overlap:
            super().draw(world_from_camera, time)
            return
        if clock is not None:
            clock.append(("start", perf_counter()))
        self._update(world_from_camera, time)
        if clock is not None:
            clock.append(("update", perf_counter()))
        self._cull_view(time)
        if clock is not None:
            clock.append(("cull", perf_counter()))
        for name in ("rgb", "seg"):
            self._submit(name)
            if clock is not None:
                clock.append((f"{name}_submit", perf_counter()))
                self._mj.mjr_finish()
                clock.append((f"{name}_raster", perf_counter()))
            self._read(name)
            if clock is not None:
                clock.append((f"{name}_read", perf_counter()))

    def render_into(self, world_from_camera: np.ndarray, time: float, rgb: np.ndarray, depth: np.ndarray,
                    segmentation: np.ndarray, instance: np.ndarray) -> None:
        if self.fast_decode:
            super().render_into(world_from_camera, time, rgb, depth, segmentation, instance)
            return
        self.draw(world_from_camera, time)
        v = self._decode()
        rgb[...], depth[...], segmentation[...], instance[...] = v.rgb, v.depth, v.segmentation, v.instance


def bench_renderer(scene, camera, shadows: str = "baked", gl: str = "auto", msaa: int = 0,
                   culling: bool = True) -> BenchMujocoRenderer:
    """A :class:`BenchMujocoRenderer`, made as ``make_renderer("mujoco", ...)`` makes the
    product one (the GL platform fixed first)."""
    configure(gl)
    return BenchMujocoRenderer(scene, camera, shadows, msaa, culling=culling)
