"""IMU / GNSS streams: averages match the truth within the noise, noise has the stated size."""

import numpy as np

from swarmgen.config import TrajectoryConfig
from swarmgen.flight.dynamics import _simulate, quat_to_matrix
from swarmgen.flight.sensors import sensor_streams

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
