"""The MuJoCo backend's fast paths give exactly the plain computation's arrays.

* decoding into caller-owned arrays (``_decode_into``, what ``render`` and the render
  job use) equals the plain decode (``_decode``: ``decode.decode_ids`` then
  ``view.make_view``, written for clarity) on real views, on id buffers with codes past
  the table, and on depths at and around the far-plane threshold, in clear air and in
  fog (the atmosphere applied to the final depth);
* with culling, the views of one frame (one time) update the scene once and then move
  only the camera; a renderer doing it equals one that updates the scene for every view
  (culling off), also when the times of consecutive views go back and forth with
  moving traffic, and the once-per-frame path is actually taken.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarmgen.config import CameraConfig, NeighborhoodConfig, SceneConfig
from swarmgen.flight import camera_rotation, world_from_camera

FIELDS = ("rgb", "depth", "segmentation", "instance")
CAM = CameraConfig(width=96, height=80)


def _into(r):
    h, w = r.camera.height, r.camera.width
    out = (np.full((h, w, 3), 7, np.uint8), np.full((h, w), -3.0, np.float32), np.full((h, w), 9, np.uint8),
           np.full((h, w), 11, np.uint16))  # junk: every value must be written
    r._decode_into(*out)
    return dict(zip(FIELDS, out))


def _assert_equal(ref, got, where):
    for f in FIELDS:
        a, b = getattr(ref, f), got[f]
        assert a.dtype == b.dtype and a.shape == b.shape, f"{f} dtype/shape differs ({where})"
        assert np.array_equal(a.view(np.uint8), b.view(np.uint8)), f"{f} differs ({where})"


@pytest.mark.parametrize("condition", [None, "foggy"])
def test_decode_into_equals_the_plain_decode(gl_platform, small_scene, small_flight, condition):
    from swarmgen.config import DatasetConfig
    from swarmgen.render import make_renderer
    from swarmgen.scene.lighting import relight

    scene = small_scene if condition is None else relight(small_scene, DatasetConfig().scene.condition_table()[condition])
    r = make_renderer("mujoco", scene, CAM)
    rng = np.random.default_rng(3)
    try:
        assert (r._atmosphere is not None) == (condition is not None)
        poses = [small_flight.world_from_camera[f, d] for f in (0, 20, 40) for d in (0, 7, 15)]
        poses.append(world_from_camera(np.array([0.0, 0.0, 30.0]), camera_rotation(30.0, -2.0, 0.0)))  # sky
        for k, T in enumerate(poses):
            r.draw(T, 0.0)
            _assert_equal(r._decode(), _into(r), f"view {k}")
        # raw buffers the renderer never produced: codes past the table (first past,
        # largest), background, and depths right at / around the far threshold
        saved = r._idc, r._depth
        try:
            idc, dz = r._idc.copy(), r._depth.copy()
            n = idc.shape[0] * idc.shape[1]
            pick = rng.choice(n, 300, replace=False)
            codes = np.concatenate([np.full(100, len(r._lut)), np.full(100, 2**24 - 1), np.zeros(100, int)])
            rows, cols = np.unravel_index(pick, idc.shape[:2])
            idc[rows, cols] = np.stack([codes & 255, (codes >> 8) & 255, (codes >> 16) & 255], 1)
            c = r.camera
            # d on both sides of the far threshold z = far * 0.9999 (in metres: the stored
            # z values next to it), and d = 0 (the far plane)
            d_thr = c.near * (c.far / (c.far * 0.9999) - 1) / (c.far - c.near)
            near_thr = np.append(d_thr * (1 + 1e-4 * np.arange(-50, 51)), 0.0).astype(np.float32)
            z = c.near * c.far / (near_thr * (c.far - c.near) + c.near)
            assert np.any(z > c.far * 0.9999) and np.any(z < c.far * 0.9999)
            more = rng.choice(n, 2 * len(near_thr), replace=False)
            r2, c2 = np.unravel_index(more, dz.shape)
            dz[r2, c2] = np.tile(near_thr, 2)
            r._idc, r._depth = idc, dz
            ref = r._decode()
            _assert_equal(ref, _into(r), "injected codes and depths")
            assert np.all(ref.instance[idc.shape[0] - 1 - rows[:200], cols[:200]] == 0)  # GL rows bottom-first
        finally:
            r._idc, r._depth = saved
    finally:
        r.close()


class _Counting:
    """The ``mujoco`` module with its scene and camera updates counted."""

    def __init__(self, mj):
        self._m, self.scene, self.camera = mj, 0, 0

    def __getattr__(self, name):
        return getattr(self._m, name)

    def mjv_updateScene(self, *a):
        self.scene += 1
        return self._m.mjv_updateScene(*a)

    def mjv_updateCamera(self, *a):
        self.camera += 1
        return self._m.mjv_updateCamera(*a)


def test_views_of_a_frame_update_the_scene_once_and_render_the_same(gl_platform):
    from swarmgen.render import make_renderer
    from swarmgen.scene import build_scene

    scene = build_scene(SceneConfig(neighborhood=NeighborhoodConfig(size=(240.0, 240.0)), traffic="moving"),
                        np.random.default_rng(0))
    tr = scene.traffic
    assert tr is not None and tr.moving.sum() >= 4
    poses, times = [], []
    for t in (0.0, 0.0, 7.5, 7.5, 7.5, 0.0, 19.0, 19.0, 7.5):  # back and forth
        x, y, _ = tr.states([t])["position"][0][tr.moving][len(poses) % 4]
        R = camera_rotation(45.0 + 70.0 * len(poses), -55.0, 0.0)
        poses.append(world_from_camera(np.array([x, y, 0.0]) - R[:, 2] * (30.0 / -R[2, 2]), R))
        times.append(t)
    every = make_renderer("mujoco", scene, CAM, culling=False)
    once = make_renderer("mujoco", scene, CAM, culling=True)
    once._mj = counter = _Counting(once._mj)
    try:
        for k, (T, t) in enumerate(zip(poses, times)):
            a = every.render(T, t)
            b = once.render(T, t)
            for f in FIELDS:
                assert np.array_equal(getattr(a, f), getattr(b, f)), f"{f} differs at view {k} (t = {t})"
            assert once.drawn < once.model.ngeom
    finally:
        every.close()
        once.close()
    # one update per run of equal times (the first view also finds the records: 2)
    runs = 1 + sum(t1 != t0 for t0, t1 in zip(times[:-1], times[1:]))
    assert counter.scene == runs + 1 and counter.camera == len(poses) - runs - 1


def test_the_bench_switches_change_how_a_view_is_computed_never_what_it_holds(gl_platform, small_scene, small_flight):
    """bench/bench_renderer.py: passes in turn, the plain decode and the stepwise
    profile give the product renderer's arrays, and the profile records every step."""
    import sys
    from pathlib import Path

    from swarmgen.render import make_renderer
    from swarmgen.render.mujoco_backend import MujocoRenderer

    sys.path.append(str(Path(__file__).resolve().parents[2] / "bench"))
    from bench_renderer import STEPS, bench_renderer

    product = make_renderer("mujoco", small_scene, CAM)
    bench = bench_renderer(small_scene, CAM)
    try:
        assert type(product) is MujocoRenderer
        assert not any(hasattr(product, a) for a in ("overlap", "fast_decode", "stages"))
        poses = [small_flight.world_from_camera[f, d] for f in (0, 25) for d in (3, 12)]
        for overlap, fast, profile in [(True, True, False), (False, True, False), (True, False, False),
                                       (False, False, False), (True, True, True)]:
            bench.overlap, bench.fast_decode = overlap, fast
            for k, T in enumerate(poses):
                bench.stages = [] if profile else None
                got = bench.render(T, 0.0)
                if profile:
                    assert [s for s, _ in bench.stages] == ["start", *STEPS]
                    assert all(b[1] >= a[1] for a, b in zip(bench.stages, bench.stages[1:]))
                ref = product.render(T, 0.0)
                _assert_equal(ref, {f: getattr(got, f) for f in FIELDS}, f"view {k} {overlap, fast, profile}")
    finally:
        product.close()
        bench.close()
