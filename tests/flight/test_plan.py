from dataclasses import replace
from pathlib import Path

import numpy as np

from swarmgen.config import AttitudeConfig, JitterConfig, TrajectoryConfig, load_yaml
from swarmgen.flight import (
    FlightPlan,
    camera_rotation,
    centre_path,
    centre_velocity,
    plan_flight,
    project,
    quaternion_wxyz,
)

ROOT = Path(__file__).resolve().parents[2]
CFG = TrajectoryConfig(frames=300)
NO_JITTER = JitterConfig(yaw=0.0, pitch=0.0, roll=0.0, position=(0.0, 0.0, 0.0))
ARRAYS = ("times", "positions", "rotations", "quaternions", "world_from_camera", "attitude",
          "K", "grid_index", "frame_index")


def _plan(cfg=CFG, seed=0, frames=None):
    return plan_flight(cfg, np.random.default_rng(seed), frames)


def _assert_same(a: FlightPlan, b: FlightPlan):
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert np.array_equal(x, y), name
    assert (a.width, a.height) == (b.width, b.height)


def test_shapes_and_times():
    p = _plan()
    F, N = 300, 16
    assert p.times.shape == (F,) and p.positions.shape == (F, N, 3)
    assert p.rotations.shape == (F, N, 3, 3) and p.quaternions.shape == (F, N, 4)
    assert p.world_from_camera.shape == (F, N, 4, 4) and p.attitude.shape == (F, N, 3)
    assert p.grid_index.shape == (N, 2) and p.frame_index.dtype == np.int64
    assert (p.width, p.height, p.n_frames, p.n_drones) == (224, 224, F, N)
    np.testing.assert_allclose(p.times, np.arange(F) * 30.0 / F)
    np.testing.assert_allclose(p.K[0, 0], 112.0)
    np.testing.assert_array_equal(p.world_from_camera[..., :3, 3], p.positions)
    np.testing.assert_array_equal(p.world_from_camera[..., :3, :3], p.rotations)
    np.testing.assert_allclose(p.rotations, camera_rotation(*np.moveaxis(p.attitude, -1, 0)), atol=1e-15)
    np.testing.assert_array_equal(p.quaternions, quaternion_wxyz(p.rotations))


def test_slicing_equals_full_plan_sliced():
    full = _plan()
    for a, b in ((0, 300), (0, 1), (37, 120), (299, 300), (150, 10)):
        _assert_same(_plan(frames=slice(a, b)), full.frames(a, b))
    part = _plan(frames=slice(100, 200))
    np.testing.assert_array_equal(part.frame_index, np.arange(100, 200))
    _assert_same(part.frames(10, 20), full.frames(110, 120))


def test_determinism_and_seed_dependence():
    _assert_same(_plan(seed=5), _plan(seed=5))
    a, b = _plan(seed=5), _plan(seed=6)
    assert np.abs(a.attitude - b.attitude).max() > 1.0
    assert np.abs(a.positions - b.positions).max() > 0.1


def test_without_jitter_follows_the_nominal_flight():
    cfg = replace(CFG, jitter=NO_JITTER)
    p = _plan(cfg)
    t = p.times
    centre = centre_path(t, cfg.path)
    np.testing.assert_allclose(p.positions.mean(axis=1), centre, atol=1e-9)  # full 4x4 grid is centred
    np.testing.assert_allclose(p.positions[..., 2], np.broadcast_to(centre[:, 2:], (300, 16)), atol=1e-12)
    # the grid rotates: drone 0's offset angle advances by rotation_rate * t
    rel = p.positions[:, 0, :2] - centre[:, :2]
    a0 = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
    np.testing.assert_allclose(np.rad2deg(a0 - a0[0]), 12.0 * t, atol=1e-9)
    # yaw follows the tangent; identical for all drones; continuous
    v = centre_velocity(t, cfg.path)
    yaw = np.deg2rad(p.attitude[..., 0])
    np.testing.assert_allclose(np.cos(yaw[:, 0]), v[:, 0] / np.hypot(v[:, 0], v[:, 1]), atol=1e-12)
    np.testing.assert_allclose(np.sin(yaw[:, 0]), v[:, 1] / np.hypot(v[:, 0], v[:, 1]), atol=1e-12)
    assert np.abs(np.diff(p.attitude[:, 0, 0])).max() < 20.0
    # pitch covers the full sweep (-70 .. -45) over one period
    pitch = p.attitude[:, 0, 1]
    assert pitch.min() < -69.9 and pitch.max() > -45.1
    np.testing.assert_allclose(pitch[0], -57.5)
    # roll by column: cols 0,1 -> -10; cols 2,3 -> +10
    roll = p.attitude[0, :, 2]
    np.testing.assert_array_equal(roll, np.where(p.grid_index[:, 1] >= 2, 10.0, -10.0))
    # the optical axis points down and forward-ish
    assert np.all(p.rotations[..., 2, 2] < -0.7)


def test_roll_middle_column_of_odd_grid_is_zero():
    cfg = TrajectoryConfig(drones=9, frames=10, jitter=NO_JITTER)
    p = _plan(cfg)
    np.testing.assert_array_equal(p.attitude[3, :, 2], [-10.0, 0.0, 10.0] * 3)


def test_jitter_is_per_drone_and_bounded():
    cfg = replace(CFG, jitter=JitterConfig(yaw=10.0, pitch=5.0, roll=5.0, position=(1.0, 2.0, 0.5)))
    p, nominal = _plan(cfg, seed=1), _plan(replace(cfg, jitter=NO_JITTER), seed=1)
    d_att = p.attitude - nominal.attitude
    d_pos = p.positions - nominal.positions
    assert np.all(np.abs(d_att).max(axis=(0, 1)) <= [10.0 + 1e-9, 5.0 + 1e-9, 5.0 + 1e-9])
    assert np.all(np.abs(d_pos).max(axis=(0, 1)) <= [1.0 + 1e-9, 2.0 + 1e-9, 0.5 + 1e-9])
    assert np.abs(d_att[..., 0]).max() > 3.0 and np.abs(d_pos[..., 1]).max() > 0.5
    # different drones get different jitter
    for q in (d_att[..., 0], d_att[..., 1], d_att[..., 2], d_pos[..., 2]):
        spread = q.std(axis=1)
        assert spread.min() > 0.0 and spread.mean() > 0.05 * np.abs(q).max()


def test_pitch_clipped():
    cfg = replace(CFG, attitude=AttitudeConfig(pitch_range=(-90.0, -88.0)),
                  jitter=JitterConfig(pitch=5.0))
    pitch = _plan(cfg).attitude[..., 1]
    assert pitch.min() == -89.9 and pitch.max() <= -83.0


def test_cameras_see_the_formation_centre_region():
    p = _plan(replace(CFG, jitter=NO_JITTER))
    ground = centre_path(p.times, CFG.path)
    ground[:, 2] = 0.0
    _, depth = project(ground[:, None, :], p.world_from_camera, p.K)
    assert np.all(depth > 0)  # the ground under the centre is in front of every camera


def test_yaml_defaults():
    cfg = load_yaml(TrajectoryConfig, ROOT / "trajectories" / "lissajous_grid.yaml")
    assert cfg == TrajectoryConfig()
    text = (ROOT / "trajectories" / "lissajous_grid.yaml").read_text()
    keys = [ln for ln in text.splitlines() if ":" in ln and not ln.lstrip().startswith("#")]
    assert len(keys) == 3 + 5 + 8 + 5 + 4 + 6 + 5 and all("#" in ln for ln in keys)
