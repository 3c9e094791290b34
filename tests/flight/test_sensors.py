"""IMU / GNSS streams: averages match the truth within the noise, noise has the stated size."""

import numpy as np

from swarmgen.config import TrajectoryConfig
from swarmgen.flight.dynamics import _simulate, quat_to_matrix
from swarmgen.flight.sensors import sensor_streams, shard_sensors

G = 9.81


def test_imu_and_gnss_against_truth():
    cfg = TrajectoryConfig(drones=2, duration=4.0, frames=20, dynamics="quadrotor")
    f = _simulate(cfg, 5)
    s = sensor_streams(f, cfg.quadrotor.sensors, 5)
    imu, gnss = s["imu"], s["gnss"]
    assert imu["gyro"].shape == f.gyro.shape and imu["time"].shape == f.times.shape
    # truth, independently: body rates = qvel angular part; specific force = R^T (a + g e3) from
    # finite differences of the stored velocities
    np.testing.assert_allclose(f.gyro, f.omega, atol=1e-12)
    h = f.times[1] - f.times[0]
    a = (f.velocity[1:] - f.velocity[:-1]) / h
    R = quat_to_matrix(f.quaternion[:-1])
    sf = np.einsum("snji,snj->sni", R, a + [0, 0, G])
    np.testing.assert_allclose(f.accel[:-1], sf, atol=1e-6)
    # averaged over the flight, readings - truth = the mean bias + noise / sqrt(M)
    q = cfg.quadrotor.sensors
    M, rate = imu["time"].size, 200.0
    for name, noise in (("gyro", q.gyro_noise), ("accel", q.accel_noise)):
        err = imu[name] - getattr(f, name) - imu[name + "_bias"]
        np.testing.assert_allclose(err.std(), noise * np.sqrt(rate), rtol=0.05)
        avg = (imu[name] - getattr(f, name)).mean(0)
        bound = 5 * noise * np.sqrt(rate) / np.sqrt(M) + np.abs(imu[name + "_bias"]).max()
        assert np.all(np.abs(avg) < bound)
    assert gnss["time"][1] - gnss["time"][0] == 1.0 / q.gnss_rate
    np.testing.assert_allclose((gnss["position"] - gnss["truth"]).std((0, 1)), q.gnss_sigma, rtol=0.3)
    s2 = sensor_streams(f, q, 5)
    np.testing.assert_array_equal(s2["imu"]["accel"], imu["accel"])


def test_shard_sensors_tile_the_flight():
    cfg = TrajectoryConfig(drones=2, duration=2.0, frames=30, dynamics="quadrotor")
    whole = shard_sensors(cfg, np.random.default_rng(3))
    parts = [shard_sensors(cfg, np.random.default_rng(3), slice(a, b)) for a, b in ((0, 7), (7, 20), (20, 30))]
    for name in whole:
        np.testing.assert_array_equal(np.concatenate([p[name] for p in parts]), whole[name])
    # 30 frames over 3 x 2 s: the last frame is at 5.8 s; streams cover [0, 5.8 s] at 200 / 10 Hz
    np.testing.assert_allclose(np.diff(whole["imu_time"]), 0.005, atol=1e-12)
    np.testing.assert_allclose(np.diff(whole["gnss_time"]), 0.1, atol=1e-12)
    assert whole["imu_time"][0] == 0.0 and whole["imu_time"][-1] >= 5.8
    assert whole["gnss_time"].size == 59
    assert parts[1]["imu_time"][0] >= 7 * 0.2 - 1e-9 and parts[1]["imu_time"][-1] < 20 * 0.2
