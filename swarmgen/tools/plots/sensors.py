"""The physical flight's records (``trajectory.dynamics: quadrotor``): reading them from
a dataset, the truths a rigid-body track implies, and ``swarmgen plot sensors``.

Truth from the stored poses (independent of the simulator's own sensor truths):

* angular velocity, body frame, over frame interval k: ``Log(R_k^T R_{k+1}) / dt``
  (rad/s; the mean body rate over [t_k, t_{k+1}) to first order in dt),
* specific force, body frame, at frame k: ``R_k^T (a_k + g e3)`` with ``a_k = (p_{k+1} -
  2 p_k + p_{k-1}) / dt^2`` from the stored positions (m/s^2; the second difference is
  the triangle-weighted mean of the acceleration over [t_{k-1}, t_{k+1}]),

where R, p are ``world_from_body``'s rotation and origin and g = 9.81 m/s^2.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ...config import SwarmgenError, TrajectoryConfig, from_dict
from ...store import BODY_SCHEMA, SENSOR_SCHEMA, ShardReader, load_manifest
from ..preview import default_path
from ..sheet import save_figure

G = 9.81


def read_flight(directory: str | os.PathLike, what: str = "body") -> dict[str, np.ndarray]:
    """The physical flight's records of every recorded shard, concatenated in frame order.

    Returns ``time`` (F,) s, ``frame_index`` (F,), ``world_from_body`` (F, N, 4, 4) and
    ``wind`` (F, N, 3) m/s world; with ``what="sensors"`` also the streams of
    ``store.SENSOR_SCHEMA`` (``imu_time`` (M,), ``gyro``/``accel`` (M, N, 3) body,
    ``gnss_time`` (G,), ``gnss_position`` (G, N, 3) world).  A kinematic dataset (its
    shards hold none of them) raises :class:`SwarmgenError` saying how to make one.
    """
    directory = Path(directory)
    m = load_manifest(directory)
    if not m.shards:
        raise SwarmgenError(f"{directory}: no rendered shard yet; run `swarmgen render` first")
    parts = []
    for i in sorted(m.shards):
        with ShardReader(m.shard_path(directory, i)) as r:
            if not r.has_body or (what == "sensors" and not r.has_sensors):
                dyn = m.config.get("trajectory", {}).get("dynamics", "kinematic")
                raise SwarmgenError(f"{directory}: holds no {'sensor streams' if what == 'sensors' else 'body poses'} "
                                    f"(trajectory.dynamics: {dyn}; only physical flights record them); render a "
                                    f"dataset with `swarmgen render --dynamics quadrotor`")
            parts.append(r.read(modalities=("sensors",) if what == "sensors" else ()))
    out = {"time": np.concatenate([p.time for p in parts]),
           "frame_index": np.concatenate([p.frame_index for p in parts])}
    for k in BODY_SCHEMA:
        out[k] = np.concatenate([p.body[k] for p in parts])
    if what == "sensors":
        for k in SENSOR_SCHEMA:
            out[k] = np.concatenate([p.sensors[k] for p in parts])
    return out


def rates_from_poses(T: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body angular velocity (F-1, N, 3) rad/s over each frame interval, from world_from_body
    T (F, N, 4, 4) at times t (F,) s; returns (interval mid times (F-1,), rates)."""
    from scipy.spatial.transform import Rotation

    R = T[..., :3, :3]
    rel = np.einsum("fnji,fnjk->fnik", R[:-1], R[1:])                    # R_k^T R_{k+1}
    w = Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_rotvec().reshape(rel.shape[:2] + (3,))
    dt = np.diff(t)[:, None, None]
    return 0.5 * (t[:-1] + t[1:]), w / dt


def specific_force_from_poses(T: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Specific force (F-2, N, 3) m/s^2 in body axes at the interior frames (times (F-2,)),
    from the second differences of the positions of T (F, N, 4, 4) at evenly spaced t (F,)."""
    p = T[..., :3, 3]
    dt = t[1] - t[0]
    a = (p[2:] - 2.0 * p[1:-1] + p[:-2]) / dt ** 2
    f_world = a + np.array([0.0, 0.0, G])
    return t[1:-1], np.einsum("fnji,fnj->fni", T[1:-1, :, :3, :3], f_world)


def window_means(ts: np.ndarray, x: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Mean of samples x (M, ...) with times ts (M,) in each window [edges[i], edges[i+1])
    (NaN for an empty window); returns (len(edges) - 1, ...)."""
    idx = np.searchsorted(edges, ts, side="right") - 1
    out = np.full((len(edges) - 1,) + x.shape[1:], np.nan)
    for i in range(len(edges) - 1):
        sel = idx == i
        if sel.any():
            out[i] = x[sel].mean(0)
    return out


def sensors_figure(fl: dict, drone: int, sigma=None, title: str = ""):
    """Figure: gyro (top row) and accelerometer (middle row) of one drone, per body axis:
    every IMU sample, their mean over each frame interval, and the truth derived from the
    stored poses (module docstring); bottom row: GNSS position minus the body position
    (linear between frames) per world axis, with +-sigma lines when ``sigma`` (3,) m is given."""
    from matplotlib.figure import Figure

    t, T = fl["time"], fl["world_from_body"][:, drone]
    imu_t = fl["imu_time"]
    fig = Figure(figsize=(15.0, 10.0), dpi=100)
    axes = fig.subplots(3, 3, sharex=True)
    mid, w_true = rates_from_poses(T[:, None], t)
    tf, f_true = specific_force_from_poses(T[:, None], t) if len(t) >= 3 else (t[:0], np.zeros((0, 1, 3)))
    gyro_mean = window_means(imu_t, fl["gyro"][:, drone], t)
    h = (t[1] - t[0]) / 2 if len(t) > 1 else 0.0          # frames are evenly spaced
    accel_mean = window_means(imu_t, fl["accel"][:, drone], np.append(t[1:-1] - h, t[-2] + h)) if len(t) >= 3 \
        else np.zeros((0, 3))
    labels = ("x forward", "y left", "z up")
    for j in range(3):
        a = axes[0, j]
        a.plot(imu_t, fl["gyro"][:, drone, j], color="tab:blue", linewidth=0.4, alpha=0.5, label="gyro samples")
        a.plot(mid, gyro_mean[:, j], "o", color="tab:blue", markersize=3, label="gyro, mean per frame interval")
        a.plot(mid, w_true[:, 0, j], color="black", linewidth=1.2, label="truth: Log(R_k^T R_k+1) / dt")
        a.set_title(f"gyro {labels[j]} (rad/s)", fontsize=9)
        b = axes[1, j]
        b.plot(imu_t, fl["accel"][:, drone, j], color="tab:orange", linewidth=0.4, alpha=0.5, label="accel samples")
        b.plot(tf, accel_mean[:, j], "o", color="tab:orange", markersize=3, label="accel, mean around the frame")
        b.plot(tf, f_true[:, 0, j], color="black", linewidth=1.2, label="truth: R^T (d2p/dt2 + g e3)")
        b.set_title(f"accelerometer {labels[j]} (m/s²)", fontsize=9)
        c = axes[2, j]
        gt = fl["gnss_time"]
        truth = np.interp(gt, t, T[:, j, 3]) if len(t) else gt * 0
        c.plot(gt, fl["gnss_position"][:, drone, j] - truth, ".", color="tab:green", markersize=3,
               label="GNSS - position (linear between frames)")
        if sigma is not None:
            for s in (-sigma[j], sigma[j]):
                c.axhline(s, color="0.4", linestyle="--", linewidth=0.8)
        c.set_title(f"GNSS error {('east', 'north', 'up')[j]} (m)" + (f", ±σ = {sigma[j]:g} m" if sigma is not None
                                                                      else ""), fontsize=9)
        c.set_xlabel("time (s)")
    for a in axes[:, 0]:
        a.legend(fontsize=7, loc="upper right")
    fig.suptitle(title or f"IMU and GNSS of drone {drone}")
    return fig


def plot_sensors(directory: str | os.PathLike, drone: int = 0, out: str | os.PathLike | None = None) -> Path:
    """Write the sensor figure of drone ``drone`` of dataset ``directory`` (a physical
    flight); returns the PNG path.  A kinematic dataset or a drone outside the swarm is a
    :class:`SwarmgenError` (one line, nothing written)."""
    m = load_manifest(directory)
    if not 0 <= drone < m.n_drones:
        raise SwarmgenError(f"--drone {drone}: the dataset has drones 0..{m.n_drones - 1}")
    fl = read_flight(directory, "sensors")
    traj = from_dict(TrajectoryConfig, m.config["trajectory"], "manifest.json config.trajectory")
    sn = traj.quadrotor.sensors
    fig = sensors_figure(fl, drone, np.asarray(sn.gnss_sigma, np.float64),
                         f"{Path(directory).resolve().name}: drone {drone}, IMU at {traj.quadrotor.rate / sn.imu_every:g} "
                         f"Hz and GNSS at {sn.gnss_rate:g} Hz against the truth of the stored poses")
    return save_figure(fig, out or default_path(directory, f"sensors-d{drone}"))
