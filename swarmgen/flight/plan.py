"""The flight plan: every drone's camera pose at every frame.

Random draws, all from the one ``rng`` passed to :func:`plan_flight`, in this fixed
order and independent of the frames requested: position jitter (n_drones * 3
series, drone-major, axes x, y, z), then yaw, pitch and roll jitter (n_drones
series each), each via :func:`~swarmgen.flight.jitter.smooth_bounded_noise`.

Swarm modes other than ``grid`` (:mod:`swarmgen.flight.swarm`) first take one 63-bit
draw, the swarm seed (:func:`flight_seed`), then the jitter as above; positions and
headings are then the mode's references (per drone) plus the same jitter (no
roll-by-column in ``independent`` flight).

With ``cfg.dynamics == "quadrotor"`` the poses come from the MuJoCo simulation of
:mod:`swarmgen.flight.dynamics` instead (no jitter, no roll-by-column: attitude is
what the flight gives); the one draw from ``rng`` is a 63-bit seed of the simulation
(wind, sensors, swarm paths), taken whatever ``frames`` is: the same value as the
kinematic swarm seed, so a seed's ``independent`` paths are the same in both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import SwarmgenError
from ..config.trajectory import TrajectoryConfig
from .camera import (
    C_BODY_FROM_CAM,
    axis_rotation,
    camera_rotation,
    intrinsics,
    quaternion_wxyz,
    world_from_camera,
)
from .dynamics import flight_times, simulate, states_at
from .formation import (
    formation_positions,
    grid_angle,
    grid_index,
    grid_offsets,
    grid_shape,
)
from .jitter import smooth_bounded_noise
from .path import centre_path, centre_velocity, path_heading
from .swarm import swarm_reference

PITCH_LIMIT = 89.9  # degrees; keeps the optical axis off the vertical


@dataclass(frozen=True, eq=False)
class FlightPlan:
    """Camera poses of N drones over F frames (arrays are not copied; treat as read-only).

    times : (F,) float64, seconds
    positions : (F, N, 3) float64, metres, world (camera centres)
    rotations : (F, N, 3, 3) float64, world_from_camera rotation
    quaternions : (F, N, 4) float64, unit (w, x, y, z), w >= 0, same rotations
    world_from_camera : (F, N, 4, 4) float64
    attitude : (F, N, 3) float64, degrees, (yaw, pitch, roll) actually used
    K : (3, 3) float64, pixels
    width, height : int, pixels
    grid_index : (N, 2) int64, (row, col) of each drone in the formation grid
    frame_index : (F,) int64, index k of each frame in the full flight
    """

    times: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray
    quaternions: np.ndarray
    world_from_camera: np.ndarray
    attitude: np.ndarray
    K: np.ndarray
    width: int
    height: int
    grid_index: np.ndarray
    frame_index: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.times.shape[0])

    @property
    def n_drones(self) -> int:
        return int(self.grid_index.shape[0])

    def frames(self, start: int | None = None, stop: int | None = None) -> "FlightPlan":
        """Frames ``start:stop`` of this plan (positions within it, Python slice rules)."""
        s = slice(start, stop)
        return FlightPlan(self.times[s], self.positions[s], self.rotations[s], self.quaternions[s],
                          self.world_from_camera[s], self.attitude[s], self.K, self.width,
                          self.height, self.grid_index, self.frame_index[s])


def plan_flight(cfg: TrajectoryConfig, rng: np.random.Generator,
                frames: slice | None = None, ground=None) -> FlightPlan:
    """Plan the flight: frame k of cfg.frames is at t_k = k * cfg.duration / cfg.frames.

    positions = centre_path(t) + Rz(grid_angle(t)) @ grid offset + position jitter
    yaw   = unwrapped heading of the centre velocity + yaw_offset + yaw jitter
    pitch = clip(mid + half * sin(2 pi t / pitch_period) + pitch jitter, -89.9, 89.9)
    roll  = sign * roll_by_column + roll jitter, sign = +1 for columns right of the
            grid's middle (larger gx), -1 left of it, 0 on the middle column of an
            odd-width grid.

    Parameters
    ----------
    cfg : TrajectoryConfig
    rng : np.random.Generator, consumed identically whatever ``frames`` is
    frames : slice of range(cfg.frames) or None for all; the result equals
        ``plan_flight(cfg, same_rng_state).frames(...)`` bit for bit.
    ground : the scene's height field (``scene.terrain.Terrain``, anything with
        ``height(xy (..., 2)) -> (...)`` metres) or None; used, and needed, only when
        ``cfg.path.altitude_reference == "terrain"``: each drone's z then gets the
        ground height under its (x, y) added (``scene.terrain.FLAT`` on a flat map;
        None there raises SwarmgenError).

    Returns
    -------
    FlightPlan with F = len(range(cfg.frames)[frames]), N = cfg.drones
    """
    k_all = np.arange(cfg.frames, dtype=np.int64)
    k = k_all if frames is None else k_all[frames]
    if cfg.dynamics == "quadrotor":
        return _physical_plan(cfg, rng, k, ground=ground)
    t = k * (cfg.duration / cfg.frames)
    if cfg.swarm.mode != "grid":
        seed = flight_seed(rng)
        yaw = swarm_reference(k_all * (cfg.duration / cfg.frames), cfg, seed)["yaw"]
        heading = np.rad2deg(np.unwrap(yaw, axis=0))[k]
        return _plan(cfg, rng, t, heading, k, ground, seed)
    # Unwrapping needs every earlier frame: compute on the full grid, then index.
    heading = np.rad2deg(path_heading(k_all * (cfg.duration / cfg.frames), cfg.path))[k]
    return _plan(cfg, rng, t, heading, k, ground)


def plan_at_times(cfg: TrajectoryConfig, rng: np.random.Generator, times: np.ndarray,
                  ground=None) -> FlightPlan:
    """The same flight evaluated at arbitrary times (e.g. inside an exposure).

    times : (T,) float64 seconds.  Rotations equal those of :func:`plan_flight` at frame
    times (yaw is not unwrapped here, which changes the attitude angles by multiples of
    360 degrees but not the poses).  ``frame_index`` is -1.  ``ground`` as in
    :func:`plan_flight`.
    """
    t = np.asarray(times, np.float64)
    if cfg.dynamics == "quadrotor":
        return _physical_plan(cfg, rng, np.full(t.shape, -1, np.int64), t, ground=ground)
    if cfg.swarm.mode != "grid":
        seed = flight_seed(rng)
        heading = np.rad2deg(swarm_reference(t, cfg, seed)["yaw"])
        return _plan(cfg, rng, t, heading, np.full(t.shape, -1, np.int64), ground, seed)
    v = centre_velocity(t, cfg.path)
    heading = np.rad2deg(np.arctan2(v[:, 1], v[:, 0]))
    return _plan(cfg, rng, t, heading, np.full(t.shape, -1, np.int64), ground)


def _plan(cfg: TrajectoryConfig, rng: np.random.Generator, t: np.ndarray, heading: np.ndarray,
          k: np.ndarray, ground=None, seed: int | None = None) -> FlightPlan:
    """Kinematic poses at times ``t`` (F,).  heading: (F,) degrees (grid) or (F, N)
    (other swarm modes, whose references come from :mod:`.swarm` with ``seed``)."""
    n, fc, att, jit = cfg.drones, cfg.formation, cfg.attitude, cfg.jitter
    # Random draws: fixed order, evaluated only at the requested times.
    noise = lambda count, amp: smooth_bounded_noise(t, count, amp, jit.max_frequency, jit.components, rng)
    pos_jitter = noise(3 * n, np.tile(np.asarray(jit.position, np.float64), n)).reshape(-1, n, 3)
    yaw_j, pitch_j, roll_j = noise(n, jit.yaw), noise(n, jit.pitch), noise(n, jit.roll)

    rows, cols = grid_shape(n, fc.rows, fc.cols)
    index = grid_index(n, rows, cols)
    if cfg.swarm.mode == "grid":
        positions = formation_positions(centre_path(t, cfg.path), grid_angle(t, fc),
                                        grid_offsets(n, rows, cols, fc.spacing)) + pos_jitter
    else:
        positions = swarm_reference(t, cfg, seed)["position"] + pos_jitter
    if cfg.path.altitude_reference == "terrain":
        if ground is None:
            raise SwarmgenError("path.altitude_reference: terrain needs the scene's ground height; plan with "
                                "plan_flight(..., ground=scene.terrain.scene_ground(scene)) or use datum")
        positions[..., 2] += ground.height(positions[..., :2])

    yaw = (heading if heading.ndim == 2 else heading[:, None]) + att.yaw_offset + yaw_j
    lo, hi = att.pitch_range
    base_pitch = (lo + hi) / 2.0 + (hi - lo) / 2.0 * np.sin(2.0 * np.pi * t / att.pitch_period)
    pitch = np.clip(base_pitch[:, None] + pitch_j, -PITCH_LIMIT, PITCH_LIMIT)
    side = np.sign(index[:, 1] - (cols - 1) / 2.0) * (cfg.swarm.mode != "independent")
    roll = side * att.roll_by_column + roll_j

    R = camera_rotation(yaw, pitch, roll)
    cam = cfg.camera
    return FlightPlan(times=t, positions=positions, rotations=R, quaternions=quaternion_wxyz(R),
                      world_from_camera=world_from_camera(positions, R),
                      attitude=np.stack([yaw, pitch, roll], axis=-1),
                      K=intrinsics(cam.width, cam.height, cam.fov), width=cam.width,
                      height=cam.height, grid_index=index, frame_index=k)


def flight_seed(rng: np.random.Generator) -> int:
    """The simulation seed of a quadrotor flight: one 63-bit draw from the flight stream."""
    return int(rng.integers(0, 2 ** 63 - 1))


def camera_from_body(cfg: TrajectoryConfig, R_body: np.ndarray, pitch_cmd: np.ndarray) -> np.ndarray:
    """World-from-camera rotations of cameras carried by bodies.

    The camera sits at the centre of mass on a mount turned about body y:
    R_cam = R_body @ Ry(-p) @ C (camera.py's body frame: x forward = optical axis at
    p = 0, y left, z up).  ``fixed``: p = mount_pitch; ``gimbal``: p = pitch_cmd -
    body pitch (body pitch = elevation of body x, asin(R[2, 0])), so with zero body
    roll the optical axis elevation equals the commanded pitch.

    R_body : (F, N, 3, 3) world_from_body ; pitch_cmd : (F,) degrees
    Returns (F, N, 3, 3) world_from_camera rotations.
    """
    q = cfg.quadrotor
    if q.camera == "fixed":
        p = np.full(R_body.shape[:2], q.mount_pitch, np.float64)
    else:
        p = np.asarray(pitch_cmd, np.float64)[:, None] - np.rad2deg(np.arcsin(np.clip(R_body[..., 2, 0], -1, 1)))
    return R_body @ axis_rotation(np.deg2rad(-p), 1) @ C_BODY_FROM_CAM


def camera_attitude(R_cam: np.ndarray) -> np.ndarray:
    """(yaw, pitch, roll) degrees of world-from-camera rotations (..., 3, 3), the
    inverse of :func:`~swarmgen.flight.camera.camera_rotation` (yaw in (-180, 180])."""
    from scipy.spatial.transform import Rotation

    B = (R_cam @ C_BODY_FROM_CAM.T).reshape(-1, 3, 3)
    zyx = np.rad2deg(Rotation.from_matrix(B).as_euler("ZYX"))
    return np.stack([zyx[:, 0], -zyx[:, 1], zyx[:, 2]], -1).reshape(R_cam.shape[:-2] + (3,))


def _physical_plan(cfg: TrajectoryConfig, rng: np.random.Generator, k: np.ndarray,
                   times: np.ndarray | None = None, ground=None) -> FlightPlan:
    """Frames ``k`` (or arbitrary ``times``) of the simulated quadrotor flight."""
    flight = simulate(cfg, flight_seed(rng), ground=ground)
    fc, n = cfg.formation, cfg.drones
    index = grid_index(n, *grid_shape(n, fc.rows, fc.cols))
    if times is None:
        t_all = flight_times(cfg)
        pos_all, Rb_all = states_at(flight, t_all)
        pitch_all = np.interp(t_all, flight.times, flight.ref_pitch)
        R_all = camera_from_body(cfg, Rb_all, pitch_all)
        att = camera_attitude(R_all)
        att[..., 0] = np.rad2deg(np.unwrap(np.deg2rad(att[..., 0]), axis=0))
        t, positions, R, att = t_all[k], pos_all[k], R_all[k], att[k]
    else:
        t = times
        positions, Rb = states_at(flight, t)
        R = camera_from_body(cfg, Rb, np.interp(t, flight.times, flight.ref_pitch))
        att = camera_attitude(R)
    cam = cfg.camera
    return FlightPlan(times=t, positions=positions, rotations=R, quaternions=quaternion_wxyz(R),
                      world_from_camera=world_from_camera(positions, R), attitude=att,
                      K=intrinsics(cam.width, cam.height, cam.fov), width=cam.width,
                      height=cam.height, grid_index=index, frame_index=k)


def body_poses(cfg: TrajectoryConfig, rng: np.random.Generator, frames: slice | None = None,
               ground=None) -> np.ndarray:
    """``world_from_body`` (F, N, 4, 4) float64 of the frames of :func:`plan_flight`
    (same rng use, same slicing rule, same ``ground``: needed when
    ``path.altitude_reference`` is terrain).  BODY axes x forward, y left, z up.  Quadrotor:
    the simulated rigid body (camera at its centre of mass).  Kinematic: the camera's
    body frame of :mod:`~swarmgen.flight.camera` (R_cam C^T; no separate airframe)."""
    k = np.arange(cfg.frames, dtype=np.int64)
    k = k if frames is None else k[frames]
    if cfg.dynamics != "quadrotor":
        p = plan_flight(cfg, rng, frames, ground=ground)
        return world_from_camera(p.positions, p.rotations @ C_BODY_FROM_CAM.T)
    pos, Rb = states_at(simulate(cfg, flight_seed(rng), ground=ground), flight_times(cfg)[k])
    return world_from_camera(pos, Rb)
