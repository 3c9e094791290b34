"""MuJoCo simulation of the quadrotor swarm flying its formation slots.

One MuJoCo model holds one free rigid body per drone (explicit mass and diagonal
inertia, no geoms, so no collisions; a gyro and an accelerometer site at the centre
of mass).  The four rotors act through ``xfrc_applied`` (force and torque at the
centre of mass, world axes): rotor i at body (x_i, y_i, 0) with thrust T_i along body
z gives the force R e3 sum T_i and the body torque (sum y_i T_i, -sum x_i T_i,
sum s_i c T_i) (moment arms plus reaction yaw torque, c = yaw_coefficient).  Each
thrust is a first-order lag of its command u (clipped to the thrust limits),
dT/dt = (u - T) / tau, integrated exactly for a command held over the step:
T_{k+1} = u_k + (T_k - u_k) exp(-dt / tau) (:func:`motor_response`).  Drag (linear +
quadratic, body axes, on the velocity relative to the wind) is added to the same
force.  Integrator: MuJoCo's semi-implicit Euler at ``rate`` Hz (timestep 1 / rate;
v += a dt, then x += v dt), gravity (0, 0, -9.81).  The controller
(:func:`swarmgen.flight.control.lee_control`) runs once per step (zero-order hold).
(The rotors were MuJoCo site actuators with ``filterexact`` dynamics at first; with
256 drones their 1024 x 1536 transmission made a step cost 6 ms instead of 0.2 ms.)

:func:`simulate` is a pure function of (TrajectoryConfig, seed); its result is cached
per process keyed by (config JSON, seed), so each shard slices the same flight.
Initial state: every drone on its slot at t = 0 with the reference velocity, the
controller's desired attitude, and motors already at their commanded thrusts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import SwarmgenError
from ..config.base import to_json
from ..config.trajectory import TrajectoryConfig
from .control import body_drag, ground_reference, lee_control, mixer, slot_reference
from .wind import mean_wind, wind_field

_CACHE: dict = {}
_CACHE_SIZE = 4
INTEGRAL_LIMIT = 5.0   # m s, anti-windup bound of the position-error integral
INTEGRAL_ZONE = 0.5    # m, the integral only runs while the position error is below this


@dataclass(frozen=True, eq=False)
class Flight:
    """The simulated flight at every physics step k (t_k = k / rate), N drones.

    times : (S,) s ; position : (S, N, 3) m world ; quaternion : (S, N, 4) (w, x, y, z)
    world_from_body ; velocity : (S, N, 3) m/s world ; omega : (S, N, 3) rad/s body ;
    thrust : (S, N, 4) N (actual rotor thrusts during step k) ; command : (S, N, 4) N
    (the controller's clipped commands at step k) ; wind : (S, N, 3) m/s world at the drone ;
    gyro : (S, N, 3) rad/s body and accel : (S, N, 3) m/s^2 body (exact specific
    force, MuJoCo gyro / accelerometer sensors at the centre of mass) ;
    ref_position : (S, N, 3) m ; ref_pitch : (S,) degrees (commanded camera pitch) ;
    wall_seconds : float, time the simulation took.
    """

    times: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray
    velocity: np.ndarray
    omega: np.ndarray
    thrust: np.ndarray
    command: np.ndarray
    wind: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    ref_position: np.ndarray
    ref_pitch: np.ndarray
    wall_seconds: float


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit (w, x, y, z) -> (..., 3, 3) rotation matrices."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    R[..., 1, 0], R[..., 1, 1], R[..., 1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    R[..., 2, 0], R[..., 2, 1], R[..., 2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return R


def build_model(cfg: TrajectoryConfig):
    """The MuJoCo model (mujoco.MjModel) of ``cfg.drones`` quadrotors (module docstring)."""
    import mujoco

    q = cfg.quadrotor
    inertia = " ".join(repr(float(v)) for v in q.inertia)
    bodies, sensors = [], []
    for i in range(cfg.drones):
        bodies.append(f'<body name="d{i}"><freejoint/><inertial pos="0 0 0" mass="{q.mass!r}" '
                      f'diaginertia="{inertia}"/><site name="c{i}"/></body>')
        sensors.append(f'<gyro site="c{i}"/><accelerometer site="c{i}"/>')
    xml = (f'<mujoco><option timestep="{1.0 / q.rate!r}" integrator="Euler" gravity="0 0 -9.81">'
           '<flag contact="disable"/></option>'
           f'<worldbody>{"".join(bodies)}</worldbody><sensor>{"".join(sensors)}</sensor></mujoco>')
    return mujoco.MjModel.from_xml_string(xml)


def motor_response(thrust: np.ndarray, command: np.ndarray, dt: float, tau: float) -> np.ndarray:
    """Rotor thrusts after ``dt`` s of a first-order lag (time constant ``tau`` s) towards
    ``command`` held constant: u + (T - u) exp(-dt / tau).  Any matching shapes, N."""
    return command + (thrust - command) * np.exp(-dt / tau)


def rotor_wrench(q, R: np.ndarray, thrust: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Force and torque (N, 3) each, N and N m, WORLD axes, of rotor thrusts (N, 4) N on
    bodies with world_from_body R (N, 3, 3) (module docstring)."""
    A = mixer(q)                                   # (f, Mx, My, Mz) = A @ T
    w = thrust @ A.T
    return R[:, :, 2] * w[:, :1], np.einsum("nij,nj->ni", R, w[:, 1:])


def flight_times(cfg: TrajectoryConfig) -> np.ndarray:
    """Frame times (F,) s of the quadrotor flight: t_k = time_scale * k * duration / frames."""
    return np.arange(cfg.frames, dtype=np.int64) * (cfg.quadrotor.time_scale * cfg.duration / cfg.frames)


def ground_key(ground) -> str | None:
    """A fingerprint of a height field (sha256 of its pickle; None for None), so the
    per-process flight cache tells flights over different ground apart."""
    if ground is None:
        return None
    import hashlib
    import pickle

    return hashlib.sha256(pickle.dumps(ground)).hexdigest()


def simulate(cfg: TrajectoryConfig, seed: int, ground=None) -> Flight:
    """Simulate the whole flight (cached per process by (config JSON, seed, ground)).

    ``ground``: the scene's height field, needed (and used) only when
    ``cfg.path.altitude_reference == "terrain"``: every reference is then lifted by
    the ground height under its commanded (x, y)
    (:func:`~swarmgen.flight.control.ground_reference`)."""
    terrain = cfg.path.altitude_reference == "terrain"
    if terrain and ground is None:
        raise SwarmgenError("path.altitude_reference: terrain needs the scene's ground height; plan with "
                            "plan_flight(..., ground=scene.terrain.scene_ground(scene)) or use datum")
    key = (to_json(cfg), int(seed)) + ((ground_key(ground),) if terrain else ())
    if key not in _CACHE:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = _simulate(cfg, int(seed), ground=ground if terrain else None)
    return _CACHE[key]


def _simulate(cfg: TrajectoryConfig, seed: int, reference=None, start=None, ground=None) -> Flight:
    """The simulation behind :func:`simulate`.  ``reference`` (optional) replaces the
    formation slots: a function of the step times (S,) s returning the dict of
    :func:`~swarmgen.flight.control.slot_reference`; ``start`` (N, 3) m (optional)
    places the drones elsewhere than on the reference at t = 0 (at rest, level);
    ``ground`` (optional) lifts the reference above it (``simulate``)."""
    import time

    import mujoco

    t0 = time.perf_counter()
    q = cfg.quadrotor
    N = cfg.drones
    dt = 1.0 / q.rate
    T_end = float(flight_times(cfg)[-1]) if cfg.frames > 1 else 0.0
    S = int(np.floor(T_end / dt + 1e-9)) + 2          # steps bracketing every frame time
    times = np.arange(S) * dt
    ref = (reference or (lambda tt: slot_reference(tt, cfg, seed)))(times)

    wind_rng, _ = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    extent = float(np.abs(ref["position"]).max()) + 50.0
    if ground is not None:
        ref = ground_reference(ref, ground)
    wind = wind_field(q.wind, cfg.path.altitude, extent, times[-1] + 1.0, wind_rng)

    m = build_model(cfg)
    d = mujoco.MjData(m)
    g = -float(m.opt.gravity[2])
    qpos = d.qpos.reshape(N, 7)
    qvel = d.qvel.reshape(N, 6)
    w_mean = mean_wind(q.wind, cfg.path.altitude)   # the controller's drag feed-forward

    def ref_at(k):
        return {name: ref[name][k] for name in ("position", "velocity", "acceleration", "yaw", "yaw_rate")}

    # initial state: on the slot, reference velocity, desired attitude, motors settled
    x0, v0 = ref["position"][0], ref["velocity"][0]
    R0 = np.repeat(np.eye(3)[None], N, 0)
    integral = np.zeros((N, 3))
    for _ in range(3):    # the desired attitude depends (through drag) on the attitude itself
        thr, R0, _ = lee_control(q, g, x0, v0, R0, np.zeros((N, 3)), ref_at(0), integral, w_mean)
    from scipy.spatial.transform import Rotation

    xyzw = Rotation.from_matrix(R0).as_quat()
    qpos[:, :3] = x0
    qpos[:, 3:] = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], 1)
    qvel[:, :3] = v0
    act = thr.copy()
    if start is not None:
        qpos[:, :3] = start
        qpos[:, 3:] = (1.0, 0.0, 0.0, 0.0)
        qvel[:] = 0.0
        act[:] = q.mass * g / 4.0
    decay = np.exp(-dt / q.motor_time_constant)

    out = {k: np.empty((S, N, 3)) for k in ("position", "velocity", "omega", "wind", "gyro", "accel")}
    quat = np.empty((S, N, 4))
    thrust = np.empty((S, N, 4))
    command = np.empty((S, N, 4))
    for k in range(S):
        x, v, W = qpos[:, :3].copy(), qvel[:, :3].copy(), qvel[:, 3:].copy()
        qk = qpos[:, 3:].copy()
        R = quat_to_matrix(qk)
        wk = wind(times[k], x)
        thr, _, ex = lee_control(q, g, x, v, R, W, ref_at(k), integral, w_mean)
        force, torque = rotor_wrench(q, R, act)
        d.xfrc_applied[1:, :3] = force + body_drag(q, R, v - wk)  # body 0 is the world
        d.xfrc_applied[1:, 3:] = torque
        out["position"][k], out["velocity"][k], out["omega"][k], out["wind"][k] = x, v, W, wk
        quat[k] = qk
        thrust[k], command[k] = act, thr
        mujoco.mj_step(m, d)
        act = thr + (act - thr) * decay                  # motor_response over this step
        sd = d.sensordata.reshape(N, 6)          # computed by mj_step's mj_forward at time t_k
        out["gyro"][k], out["accel"][k] = sd[:, :3], sd[:, 3:]
        near = np.linalg.norm(ex, axis=-1, keepdims=True) < INTEGRAL_ZONE      # conditional integration
        integral = np.clip(integral + np.where(near, ex, 0.0) * dt, -INTEGRAL_LIMIT, INTEGRAL_LIMIT)
    quat *= np.where(quat[..., :1] < 0, -1.0, 1.0)
    return Flight(times=times, position=out["position"], quaternion=quat, velocity=out["velocity"],
                  omega=out["omega"], thrust=thrust, command=command, wind=out["wind"], gyro=out["gyro"],
                  accel=out["accel"], ref_position=ref["position"], ref_pitch=ref["pitch"],
                  wall_seconds=time.perf_counter() - t0)


def states_at(flight: Flight, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body positions (T, N, 3) m and world_from_body rotations (T, N, 3, 3) at times
    ``t`` (T,) s inside the flight: cubic Hermite in position (with the velocities),
    spherical-linear in attitude between the bracketing physics steps; at step times
    exactly the simulated state."""
    t = np.asarray(t, np.float64)
    dt = flight.times[1] - flight.times[0]
    s = t / dt
    i = np.clip(np.floor(s + 1e-9).astype(np.int64), 0, flight.times.size - 2)
    u = np.clip(s - i, 0.0, 1.0)[:, None, None]
    p0, p1 = flight.position[i], flight.position[i + 1]
    v0, v1 = flight.velocity[i] * dt, flight.velocity[i + 1] * dt
    h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
    pos = h00 * p0 + h10 * v0 + h01 * p1 + h11 * v1
    q0, q1 = flight.quaternion[i], flight.quaternion[i + 1]
    dot = np.sum(q0 * q1, -1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    ang = np.arccos(np.clip(np.abs(dot), -1.0, 1.0))
    sin = np.sin(ang)
    small = sin < 1e-9
    a = np.where(small, 1.0 - u, np.sin((1.0 - u) * ang) / np.where(small, 1.0, sin))
    b = np.where(small, u, np.sin(u * ang) / np.where(small, 1.0, sin))
    qq = a * q0 + b * q1
    qq /= np.linalg.norm(qq, axis=-1, keepdims=True)
    return pos, quat_to_matrix(qq)
