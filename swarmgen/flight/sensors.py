"""IMU and GNSS-like readings of a simulated quadrotor flight (true poses stay exact).

IMU, at every ``imu_every``-th physics step (rate r = sim rate / imu_every):
    reading = truth + bias(t) + n,  n ~ N(0, density^2 r)  (white noise of the given
    density, per sqrt(Hz), band-limited to r / 2),
    bias(t_{k+1}) = bias(t_k) + N(0, walk^2 / r)  (random walk, density per s per
    sqrt(Hz)), bias(0) = 0.
Truth: the MuJoCo gyro (body angular velocity) and accelerometer (specific force
R^T (a - g), body axes) at the centre of mass, from :class:`~swarmgen.flight.dynamics.Flight`.
GNSS: body position at ``gnss_rate`` Hz (times k / gnss_rate inside the flight,
cubic Hermite between physics steps) plus white Gaussian error of ``gnss_sigma``.
Draw order from the generator: gyro noise, gyro walk, accel noise, accel walk, GNSS.
"""

from __future__ import annotations

import numpy as np

from ..config.base import to_json
from ..config.trajectory import SensorConfig
from .dynamics import Flight, flight_times, ground_key, simulate, states_at
from .plan import flight_seed


def sensor_rng(seed: int) -> np.random.Generator:
    """The sensors' generator of a flight seed (second child; the wind takes the first)."""
    return np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[1])


def imu_readings(flight: Flight, cfg: SensorConfig, rng: np.random.Generator) -> dict:
    """Noisy IMU. Returns ``time`` (M,) s, ``gyro`` (M, N, 3) rad/s, ``accel`` (M, N, 3)
    m/s^2 (body axes), ``gyro_bias`` / ``accel_bias`` (M, N, 3) the biases used."""
    idx = np.arange(0, flight.times.size, cfg.imu_every)
    rate = 1.0 / (flight.times[1] - flight.times[0]) / cfg.imu_every
    out = {"time": flight.times[idx]}
    for name, truth, noise, walk in (("gyro", flight.gyro, cfg.gyro_noise, cfg.gyro_bias_walk),
                                     ("accel", flight.accel, cfg.accel_noise, cfg.accel_bias_walk)):
        shape = truth[idx].shape
        white = rng.standard_normal(shape) * noise * np.sqrt(rate)
        steps = rng.standard_normal(shape) * walk / np.sqrt(rate)
        bias = np.concatenate([np.zeros((1,) + shape[1:]), np.cumsum(steps[:-1], axis=0)])
        out[name] = truth[idx] + bias + white
        out[name + "_bias"] = bias
    return out


def gnss_readings(flight: Flight, cfg: SensorConfig, rng: np.random.Generator) -> dict:
    """Noisy positions. Returns ``time`` (G,) s, ``position`` (G, N, 3) m world, ``truth`` (G, N, 3)."""
    t = np.arange(0.0, flight.times[-1] + 1e-9, 1.0 / cfg.gnss_rate)
    truth, _ = states_at(flight, t)
    noise = rng.standard_normal(truth.shape) * np.asarray(cfg.gnss_sigma, np.float64)
    return {"time": t, "position": truth + noise, "truth": truth}


def sensor_streams(flight: Flight, cfg: SensorConfig, seed: int) -> dict:
    """Both streams of a flight simulated with ``seed``: {"imu": ..., "gnss": ...}."""
    rng = sensor_rng(seed)
    return {"imu": imu_readings(flight, cfg, rng), "gnss": gnss_readings(flight, cfg, rng)}


_CACHE: dict = {}


def shard_sensors(cfg, rng: np.random.Generator, frames: slice | None = None, ground=None) -> dict:
    """The sensor samples of a shard: every IMU / GNSS sample with a time stamp in
    [t(first frame), t(frame after the last)) (the last shard: up to the flight's end),
    cut from the streams of the whole flight, so shards of any size tile them bit for
    bit.  ``rng`` is the flight stream, used as :func:`~swarmgen.flight.plan_flight`
    uses it; ``ground`` as there (needed when ``path.altitude_reference`` is terrain).
    Quadrotor dynamics only.

    Returns a dict of float64 arrays (N drones): ``imu_time`` (M,) s, ``gyro`` (M, N, 3)
    rad/s, ``accel`` (M, N, 3) m/s^2 (body axes x forward, y left, z up), ``gnss_time``
    (G,) s, ``gnss_position`` (G, N, 3) m world.
    """
    if cfg.dynamics != "quadrotor":
        raise ValueError("shard_sensors: sensors exist for dynamics: quadrotor only")
    seed = flight_seed(rng)
    terrain = cfg.path.altitude_reference == "terrain"
    key = (to_json(cfg), seed) + ((ground_key(ground),) if terrain else ())
    if key not in _CACHE:
        _CACHE.clear()
        _CACHE[key] = sensor_streams(simulate(cfg, seed, ground=ground), cfg.quadrotor.sensors, seed)
    s = _CACHE[key]
    t = flight_times(cfg)
    k = np.arange(cfg.frames)[frames if frames is not None else slice(None)]
    lo = t[k[0]] if k.size else np.inf
    hi = t[k[-1] + 1] if k.size and k[-1] + 1 < t.size else np.inf
    imu = (s["imu"]["time"] >= lo - 1e-9) & (s["imu"]["time"] < hi - 1e-9)
    gnss = (s["gnss"]["time"] >= lo - 1e-9) & (s["gnss"]["time"] < hi - 1e-9)
    return {"imu_time": s["imu"]["time"][imu], "gyro": s["imu"]["gyro"][imu], "accel": s["imu"]["accel"][imu],
            "gnss_time": s["gnss"]["time"][gnss], "gnss_position": s["gnss"]["position"][gnss]}
