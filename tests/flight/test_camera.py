import numpy as np
from scipy.spatial.transform import Rotation

from swarmgen.flight import camera_rotation, intrinsics, pixel_rays, project, quaternion_wxyz, world_from_camera

K = intrinsics(224, 224, 90.0)


def _random_attitudes(n=200, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-180, 180, n), rng.uniform(-89, 89, n), rng.uniform(-60, 60, n)


def test_intrinsics():
    np.testing.assert_allclose(K, [[112.0, 0, 111.5], [0, 112.0, 111.5], [0, 0, 1]])
    K2 = intrinsics(256, 192, 60.0)
    np.testing.assert_allclose(K2[0, 0], 128.0 / np.tan(np.deg2rad(30.0)))
    assert K2[1, 1] == K2[0, 0] and K2[0, 2] == 127.5 and K2[1, 2] == 95.5


def test_zero_attitude_axes():
    R = camera_rotation(0.0, 0.0, 0.0)
    np.testing.assert_allclose(R[:, 2], [1, 0, 0], atol=1e-15)   # looks east
    np.testing.assert_allclose(R[:, 0], [0, -1, 0], atol=1e-15)  # image right = south
    np.testing.assert_allclose(R[:, 1], [0, 0, -1], atol=1e-15)  # image down = world down


def test_yaw_and_pitch_direction():
    np.testing.assert_allclose(camera_rotation(90.0, 0.0, 0.0)[:, 2], [0, 1, 0], atol=1e-15)
    R = camera_rotation(30.0, -50.0, 0.0)
    c = np.cos(np.deg2rad(50.0))
    np.testing.assert_allclose(R[:, 2], [c * np.cos(np.deg2rad(30)), c * np.sin(np.deg2rad(30)),
                                         -np.sin(np.deg2rad(50.0))], atol=1e-15)
    assert R[2, 2] < 0  # looks down
    assert camera_rotation(0.0, 20.0, 0.0)[2, 2] > 0
    np.testing.assert_allclose(camera_rotation(0.0, -90.0, 0.0)[:, 2], [0, 0, -1], atol=1e-15)
    # the horizontal image axis stays level without roll
    yaw, pitch, _ = _random_attitudes()
    np.testing.assert_allclose(camera_rotation(yaw, pitch, 0.0)[:, 2, 0], 0.0, atol=1e-15)


def test_roll_sign_positive_is_clockwise_from_behind():
    R = camera_rotation(0.0, 0.0, 10.0)
    # optical axis unchanged; camera right side dips below the horizon
    np.testing.assert_allclose(R[:, 2], [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(R[2, 0], -np.sin(np.deg2rad(10.0)), atol=1e-15)
    # a level point to the right of the view moves up in the image (smaller v)
    T = world_from_camera(np.zeros(3), R)
    uv, _ = project(np.array([10.0, -3.0, 0.0]), T, K)
    assert uv[0] > K[0, 2] and uv[1] < K[1, 2] - 1.0
    uv_neg, _ = project(np.array([10.0, -3.0, 0.0]), world_from_camera(np.zeros(3), camera_rotation(0, 0, -10.0)), K)
    assert uv_neg[1] > K[1, 2] + 1.0


def test_rotations_are_proper():
    R = camera_rotation(*_random_attitudes())
    assert R.shape == (200, 3, 3)
    np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)


def test_quaternion_matches_matrix():
    R = camera_rotation(*_random_attitudes()).reshape(20, 10, 3, 3)
    q = quaternion_wxyz(R)
    assert q.shape == (20, 10, 4)
    assert np.all(q[..., 0] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-14)
    back = Rotation.from_quat(np.concatenate([q[..., 1:], q[..., :1]], -1).reshape(-1, 4)).as_matrix()
    np.testing.assert_allclose(back.reshape(R.shape), R, atol=1e-12)
    # identity and a 90 deg turn about z, by hand
    np.testing.assert_allclose(quaternion_wxyz(np.eye(3)), [1, 0, 0, 0])
    Rz = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    np.testing.assert_allclose(quaternion_wxyz(Rz), [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-15)


def test_world_from_camera_maps_camera_to_world():
    yaw, pitch, roll = _random_attitudes(5)
    R = camera_rotation(yaw, pitch, roll)
    pos = np.random.default_rng(1).normal(size=(5, 3)) * 50
    T = world_from_camera(pos, R)
    assert T.shape == (5, 4, 4)
    np.testing.assert_array_equal(T[:, 3], np.broadcast_to([0, 0, 0, 1.0], (5, 4)))
    p_cam = np.array([1.0, 2.0, 3.0, 1.0])
    np.testing.assert_allclose(T @ p_cam, np.concatenate([R @ p_cam[:3] + pos, np.ones((5, 1))], -1))


def test_projection_principal_point_right_and_below():
    pos = np.array([5.0, -7.0, 60.0])
    T = world_from_camera(pos, camera_rotation(0.0, 0.0, 0.0))
    uv, depth = project(pos + [20.0, 0, 0], T, K)
    np.testing.assert_allclose(uv, [111.5, 111.5], atol=1e-12)
    np.testing.assert_allclose(depth, 20.0)
    uv_r, _ = project(pos + [20.0, -2.0, 0], T, K)   # south = camera right when facing east
    uv_b, _ = project(pos + [20.0, 0, -2.0], T, K)   # below
    assert uv_r[0] > 111.5 + 10 and abs(uv_r[1] - 111.5) < 1e-9
    assert uv_b[1] > 111.5 + 10 and abs(uv_b[0] - 111.5) < 1e-9
    np.testing.assert_allclose(uv_r[0], 111.5 + 112.0 * 2.0 / 20.0)
    # the 90 deg horizontal fov edge lands on the outer edge of the edge pixels
    uv_e, _ = project(pos + [20.0, -20.0, 0], T, K)
    np.testing.assert_allclose(uv_e[0], 223.5)
    _, d_behind = project(pos - [20.0, 0, 0], T, K)
    assert d_behind < 0


def test_projection_any_attitude_and_batch():
    yaw, pitch, roll = _random_attitudes(50, seed=2)
    R = camera_rotation(yaw, pitch, roll)
    pos = np.random.default_rng(3).normal(size=(50, 3)) * 30
    T = world_from_camera(pos, R)
    pts = pos + 15.0 * R[:, :, 2] + 3.0 * R[:, :, 0] - 1.5 * R[:, :, 1]
    uv, depth = project(pts, T, K)
    assert uv.shape == (50, 2) and depth.shape == (50,)
    np.testing.assert_allclose(depth, 15.0, atol=1e-10)
    np.testing.assert_allclose(uv, np.broadcast_to([111.5 + 112 * 3 / 15, 111.5 - 112 * 1.5 / 15], (50, 2)), atol=1e-10)


def test_pixel_rays_round_trip():
    R = camera_rotation(40.0, -60.0, 8.0)
    T = world_from_camera([1.0, 2.0, 50.0], R)
    rows, cols = np.meshgrid(np.arange(0, 224, 37), np.arange(0, 224, 23), indexing="ij")
    o, d, factor = pixel_rays(K, T, rows, cols)
    assert o.shape == rows.shape + (3,) and d.shape == rows.shape + (3,) and factor.shape == rows.shape
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-14)
    np.testing.assert_allclose(o, np.broadcast_to([1.0, 2.0, 50.0], o.shape))
    s = 33.0
    uv, depth = project(o + s * d, T, K)
    np.testing.assert_allclose(uv[..., 0], cols, atol=1e-9)
    np.testing.assert_allclose(uv[..., 1], rows, atol=1e-9)
    np.testing.assert_allclose(depth, s * factor, atol=1e-10)
    assert factor.max() < 1.0 and factor.min() > 0.5
    # centre pixel of an odd-size image lies on the optical axis
    K3 = intrinsics(5, 5, 90.0)
    _, dc, fc = pixel_rays(K3, T, 2, 2)
    np.testing.assert_allclose(dc, R[:, 2], atol=1e-15)
    assert fc == 1.0


def test_pixel_rays_batch_of_cameras():
    R = camera_rotation(np.array([0.0, 90.0]), -45.0, 0.0)
    T = world_from_camera(np.zeros((2, 3)), R)
    o, d, f = pixel_rays(K, T[:, None, None], np.zeros((3, 4)), np.zeros((3, 4)))
    assert d.shape == (2, 3, 4, 3) and f.shape == (2, 3, 4)
    uv, _ = project(o + d, T[:, None, None], K)
    np.testing.assert_allclose(uv, 0.0, atol=1e-9)
