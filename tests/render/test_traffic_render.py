"""Moving traffic in both backends against the independent ray cast of the scene
posed at the frame's time (``scene.merged(time=t)``), as test_backends does for the
static scene."""

from __future__ import annotations

import numpy as np
import pytest

from swarmgen.config import CameraConfig, NeighborhoodConfig, SceneConfig
from swarmgen.flight import camera_rotation, intrinsics, pixel_rays, world_from_camera
from tests.support import RayCaster, depth_tolerance

BACKENDS = ("mujoco", "pyrender")
CAM = CameraConfig(width=80, height=80)
TIMES = (4.0, 13.7)


@pytest.fixture(scope="module")
def moving_scene():
    from swarmgen.scene import build_scene

    cfg = SceneConfig(neighborhood=NeighborhoodConfig(size=(240.0, 240.0)), traffic="moving")
    scene = build_scene(cfg, np.random.default_rng(0))
    assert scene.traffic is not None and scene.traffic.moving.sum() >= 4
    return scene


@pytest.fixture(scope="module")
def shots(moving_scene):
    """[(time, (4, 4) pose)]: per time, oblique views from 25 m onto three moving vehicles."""
    tr = moving_scene.traffic
    out = []
    for t in TIMES:
        st = tr.states([t])
        pos = st["position"][0][tr.moving]
        driving = np.flatnonzero(np.linalg.norm(st["velocity"][0][tr.moving], axis=-1) > 1.0)
        assert len(driving) >= 3
        for k, v in enumerate(driving[:3]):
            x, y, _ = pos[v]
            yaw = 40.0 + 100.0 * k
            R = camera_rotation(yaw, -60.0, 0.0)
            fwd = R[:, 2]
            eye = np.array([x, y, 0.0]) - fwd * (15.0 / -fwd[2])
            out.append((t, world_from_camera(eye, R)))
    return out


def _truth(scene, t, T):
    caster = RayCaster(scene, time=t)
    K = intrinsics(CAM.width, CAM.height, CAM.fov)
    rows, cols = np.mgrid[0:CAM.height, 0:CAM.width]
    o, d, per_metre = pixel_rays(K, T, rows.ravel(), cols.ravel())
    dist, face = caster.cast(o, d)
    depth = np.where(np.isfinite(dist), dist * per_metre, 0.0).reshape(rows.shape)
    hit = (depth > 0) & (depth < CAM.far * 0.999)
    f = np.where(hit.ravel(), face, 0)
    inst = np.where(hit.ravel(), caster.instance_id[f], 0).reshape(rows.shape)
    cls = np.where(hit.ravel(), caster.class_id[f], 0).reshape(rows.shape)
    return np.where(hit, depth, 0.0), hit, cls, inst


@pytest.fixture(scope="module")
def truths(moving_scene, shots):
    return [_truth(moving_scene, t, T) for t, T in shots]


@pytest.mark.parametrize("backend", BACKENDS)
def test_moving_vehicles_match_ray_cast_at_frame_time(gl_platform, moving_scene, shots, truths, backend):
    from swarmgen.render import make_renderer

    tr = moving_scene.traffic
    moving_ids = set(tr.instance_id[tr.moving].tolist())
    with make_renderer(backend, moving_scene, CAM) as r:
        # render out of time order: a renderer keeps no state between frames
        views = {i: r.render(shots[i][1], time=shots[i][0]) for i in reversed(range(len(shots)))}
    n_moving_px = 0
    for i, (t, _T) in enumerate(shots):
        depth, hit, cls, inst = truths[i]
        v = views[i]
        on_vehicle = hit & np.isin(inst, list(moving_ids))
        n_moving_px += on_vehicle.sum()
        assert np.mean(v.instance[hit] == inst[hit]) >= 0.98, (backend, t)
        assert np.mean(v.segmentation[hit] == cls[hit]) >= 0.98, (backend, t)
        # the moving vehicles' own pixels: labels and depth as the posed ray cast
        assert np.mean(v.instance[on_vehicle] == inst[on_vehicle]) >= 0.95, (backend, t)
        err = np.abs(v.depth[on_vehicle].astype(np.float64) - depth[on_vehicle])
        assert np.median(err) < 0.01 and np.mean(err <= depth_tolerance(depth[on_vehicle])) >= 0.9
    assert n_moving_px > 300  # the views do see moving vehicles


def test_ray_cast_at_time_zero_differs(moving_scene, shots, truths):
    """The check above is not vacuous: at t = 0 the vehicles stand elsewhere."""
    tr = moving_scene.traffic
    same = total = 0
    for (_t, T), (_, hit, _, inst) in list(zip(shots, truths))[3:]:
        _, _, _, inst0 = _truth(moving_scene, None, T)
        on = hit & np.isin(inst, tr.instance_id[tr.moving])
        same, total = same + np.sum(inst0[on] == inst[on]), total + on.sum()
    assert total > 100 and same / total < 0.5
