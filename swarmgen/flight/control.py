"""Formation-slot references and the geometric SE(3) tracking controller.

Reference (:func:`slot_reference`): drone i follows its formation slot
``p_i(tau) = c(tau) + Rz(theta(tau)) o_i`` (see :mod:`swarmgen.flight.path` and
:mod:`swarmgen.flight.formation`) on the kinematic clock ``tau = t / s``
(``s`` = ``QuadrotorConfig.time_scale``).  Derivatives are the exact closed forms:

* centre ``c``: x, y = A sin(w tau + phi)  ->  A w cos(.), -A w^2 sin(.);
  z = z0 + Az sin(wz tau)  ->  Az wz cos(.), -Az wz^2 sin(.);
* grid angle theta = theta0 + r tau (r constant, rad/s):
  d/dtau Rz(theta) o = r Rz(theta) (-oy, ox),  d^2/dtau^2 Rz(theta) o = -r^2 Rz(theta) o;
* chain rule to physical time: d/dt = (1/s) d/dtau, d^2/dt^2 = (1/s^2) d^2/dtau^2;
* yaw = heading of the centre velocity + yaw_offset, yaw rate
  (vx ay - vy ax) / (vx^2 + vy^2) (from d/dt atan2(vy, vx));
* pitch (camera, commanded) = the kinematic base pitch at tau, without jitter.

Controller (:func:`lee_control`): Lee, Leok & McClamroch, "Geometric tracking control
of a quadrotor UAV on SE(3)", CDC 2010, vectorised over drones, with gains normalised
by mass and inertia, plus an integral of the position error and a feed-forward of
the nominal body drag on the reference velocity relative to the mean wind (the
integral runs only while |e_x| < 0.5 m and is bounded to 5 m s, see
:mod:`swarmgen.flight.dynamics`, so a large step does not wind it up):

    F   = m (-kx e_x - kv e_v - ki int e_x + a_d + g e3) - D(R, v_d - w_mean)
    b3d = F / |F|  (tilt of F capped at tilt_limit),  b1c = (cos yaw, sin yaw, 0)
    R_d = [b2d x b3d, b2d, b3d],  b2d = b3d x b1c / |b3d x b1c|
    f   = F . R e3
    e_R = vee(R_d^T R - R^T R_d) / 2,  e_W = W - R^T R_d W_d,  W_d = R_d^T (0, 0, yaw_rate)
    M   = J (-kR e_R - kW e_W) + W x J W     (the W_d-derivative terms are neglected)

BODY axes: x forward, y left, z up; rotors in the order front-left, rear-left,
rear-right, front-right at (+-rx, +-ry), spin signs (+1, -1, +1, -1) (diagonal pairs
turn the same way), rotor i gives thrust T_i along body z and reaction torque
s_i c T_i about body z (c = yaw_coefficient).
"""

from __future__ import annotations

import numpy as np

from ..config.trajectory import QuadrotorConfig, TrajectoryConfig
from .formation import grid_offsets, grid_shape
from .swarm import swarm_reference

SPIN = np.array([1.0, -1.0, 1.0, -1.0])


def rotor_positions(q: QuadrotorConfig) -> np.ndarray:
    """(4, 2) float64, metres, body (x, y) of the rotors: FL, RL, RR, FR."""
    rx, ry = q.rotor_offset
    return np.array([[rx, ry], [-rx, ry], [-rx, -ry], [rx, -ry]], np.float64)


def mixer(q: QuadrotorConfig) -> np.ndarray:
    """(4, 4) matrix A with (f, Mx, My, Mz) = A @ (T1..T4): N and N m, body axes."""
    xy = rotor_positions(q)
    return np.stack([np.ones(4), xy[:, 1], -xy[:, 0], SPIN * q.yaw_coefficient])


_MIXER_INV: dict = {}


def _mixer_inverse(q: QuadrotorConfig) -> np.ndarray:
    key = (q.rotor_offset, q.yaw_coefficient)
    if key not in _MIXER_INV:
        _MIXER_INV[key] = np.linalg.inv(mixer(q))
    return _MIXER_INV[key]


def body_drag(q: QuadrotorConfig, R: np.ndarray, v_air: np.ndarray) -> np.ndarray:
    """Drag force in WORLD axes, (N, 3) newtons, of velocities relative to the air.

    F_body = -(c_lin * v_b + c_quad * |v_b| * v_b) componentwise, v_b = R^T v_air.
    R : (N, 3, 3) world_from_body; v_air : (N, 3) m/s, world.
    """
    vb = np.einsum("nji,nj->ni", R, v_air)
    fb = -(np.asarray(q.drag_linear) * vb + np.asarray(q.drag_quadratic) * np.abs(vb) * vb)
    return np.einsum("nij,nj->ni", R, fb)


def slot_reference(t: np.ndarray, cfg: TrajectoryConfig, seed: int | None = None) -> dict:
    """Formation-slot references at physical times ``t``.

    Parameters
    ----------
    t : (T,) float64, seconds (physical, quadrotor clock), increasing (yaw is unwrapped)
    cfg : TrajectoryConfig
    seed : the flight seed; needed by ``swarm.mode: independent`` only (other non-grid
        modes: :func:`swarmgen.flight.swarm.swarm_reference` on tau = t / s, its
        derivatives divided by s and s^2, yaw unwrapped along t)

    Returns
    -------
    dict of float64 arrays: ``position``, ``velocity``, ``acceleration`` (T, N, 3)
    metres, m/s, m/s^2, world; ``yaw``, ``yaw_rate`` (T,) rad, rad/s ((T, N) in the
    non-grid swarm modes); ``pitch`` (T,) degrees (commanded camera pitch)
    """
    s = cfg.quadrotor.time_scale
    tau = np.asarray(t, np.float64) / s
    att = cfg.attitude
    lo, hi = att.pitch_range
    pitch = (lo + hi) / 2.0 + (hi - lo) / 2.0 * np.sin(2.0 * np.pi * tau / att.pitch_period)
    if cfg.swarm.mode != "grid":
        r = swarm_reference(tau, cfg, seed)
        return {"position": r["position"], "velocity": r["velocity"] / s, "acceleration": r["acceleration"] / (s * s),
                "yaw": np.unwrap(r["yaw"], axis=0) + np.deg2rad(att.yaw_offset), "yaw_rate": r["yaw_rate"] / s,
                "pitch": pitch}
    p = cfg.path
    A = np.asarray(p.amplitude, np.float64)
    w = 2.0 * np.pi * np.asarray(p.freq, np.float64) / p.period
    wz = 2.0 * np.pi / p.altitude_period
    arg = tau[:, None] * w + np.asarray(p.phase, np.float64)
    c = np.concatenate([A * np.sin(arg), (p.altitude + p.altitude_amplitude * np.sin(wz * tau))[:, None]], 1)
    cd = np.concatenate([A * w * np.cos(arg), (p.altitude_amplitude * wz * np.cos(wz * tau))[:, None]], 1)
    cdd = np.concatenate([-A * w * w * np.sin(arg),
                          (-p.altitude_amplitude * wz * wz * np.sin(wz * tau))[:, None]], 1)

    fc = cfg.formation
    rows, cols = grid_shape(cfg.drones, fc.rows, fc.cols)
    o = grid_offsets(cfg.drones, rows, cols, fc.spacing)                       # (N, 2)
    th = np.deg2rad(fc.rotation_offset + fc.rotation_rate * tau)[:, None]      # (T, 1)
    r = np.deg2rad(fc.rotation_rate)
    ct, st = np.cos(th), np.sin(th)
    rot = np.stack([ct * o[:, 0] - st * o[:, 1], st * o[:, 0] + ct * o[:, 1]], -1)   # Rz(theta) o, (T, N, 2)
    perp = np.stack([-rot[..., 1], rot[..., 0]], -1)                                   # Rz(theta) (-oy, ox)

    pos = np.repeat(c[:, None], cfg.drones, 1)
    vel = np.repeat(cd[:, None], cfg.drones, 1)
    acc = np.repeat(cdd[:, None], cfg.drones, 1)
    pos[..., :2] += rot
    vel[..., :2] += r * perp
    acc[..., :2] -= r * r * rot

    heading = np.unwrap(np.arctan2(cd[:, 1], cd[:, 0]))
    yaw_rate = (cd[:, 0] * cdd[:, 1] - cd[:, 1] * cdd[:, 0]) / np.maximum(cd[:, 0] ** 2 + cd[:, 1] ** 2, 1e-12)
    return {"position": pos, "velocity": vel / s, "acceleration": acc / (s * s),
            "yaw": heading + np.deg2rad(att.yaw_offset), "yaw_rate": yaw_rate / s, "pitch": pitch}


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays (np.cross without its per-call overhead)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], -1)


def _unit(a: np.ndarray) -> np.ndarray:
    return a / np.sqrt(np.einsum("ni,ni->n", a, a))[:, None]


def _vee(S: np.ndarray) -> np.ndarray:
    return np.stack([S[..., 2, 1], S[..., 0, 2], S[..., 1, 0]], -1)


def desired_rotation(F: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """R_d (N, 3, 3) world_from_body with b3 along F (N, 3) and b1 towards ``yaw`` (N,) rad."""
    b3 = _unit(F)
    b1c = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], -1)
    b2 = _unit(_cross(b3, b1c))
    return np.stack([_cross(b2, b3), b2, b3], -1)


def limit_tilt(F: np.ndarray, tilt_deg: float) -> np.ndarray:
    """Cap the angle of force vectors F (N, 3) from +z at ``tilt_deg``, keeping the
    vertical part (at least 10 % of |F| upwards) and shrinking the horizontal part."""
    h = np.sqrt(F[:, 0] ** 2 + F[:, 1] ** 2)
    Fz = np.maximum(F[:, 2], 0.1 * np.sqrt(h * h + F[:, 2] ** 2))
    hmax = Fz * np.tan(np.deg2rad(tilt_deg))
    k = np.where(h > hmax, hmax / np.maximum(h, 1e-300), 1.0)
    return np.concatenate([F[:, :2] * k[:, None], Fz[:, None]], -1)


def lee_control(q: QuadrotorConfig, g: float, x, v, R, W, ref: dict, integral, w_mean) -> tuple:
    """One step of the SE(3) controller for N drones (module docstring).

    Parameters
    ----------
    q : QuadrotorConfig ; g : float, m/s^2
    x, v : (N, 3) position m, velocity m/s, world
    R : (N, 3, 3) world_from_body ; W : (N, 3) rad/s, body angular velocity
    ref : dict with ``position``, ``velocity``, ``acceleration`` (N, 3), ``yaw``,
        ``yaw_rate`` (N,) (broadcastable)
    integral : (N, 3) m s, integral of the position error (updated by the caller)
    w_mean : (3,) m/s, mean wind used for the drag feed-forward

    Returns
    -------
    thrusts (N, 4) N, clipped to [thrust_min, thrust_max]; R_d (N, 3, 3); e_x (N, 3) m
    """
    n = x.shape[0]
    e3 = np.array([0.0, 0.0, 1.0])
    ex = x - ref["position"]
    ev = v - ref["velocity"]
    F = q.mass * (-q.position_gain * ex - q.velocity_gain * ev - q.integral_gain * integral
                  + ref["acceleration"] + g * e3)
    F = F - body_drag(q, R, ref["velocity"] - np.asarray(w_mean, np.float64))
    F = limit_tilt(F, q.tilt_limit)
    yaw = np.broadcast_to(ref["yaw"], (n,))
    Rd = desired_rotation(F, yaw)
    f = np.einsum("ni,ni->n", F, R[:, :, 2])
    eR = 0.5 * _vee(np.einsum("nji,njk->nik", Rd, R) - np.einsum("nji,njk->nik", R, Rd))
    Wd = np.broadcast_to(ref["yaw_rate"], (n,))[:, None] * Rd[:, 2, :]       # R_d^T (0, 0, r)
    eW = W - np.einsum("nji,nj->ni", R, np.einsum("njk,nk->nj", Rd, Wd))
    J = np.asarray(q.inertia, np.float64)
    M = J * (-q.attitude_gain * eR - q.rate_gain * eW) + _cross(W, J * W)
    wrench = np.concatenate([f[:, None], M], -1)                                # (N, 4)
    T = wrench @ _mixer_inverse(q).T
    return np.clip(T, q.thrust_min, q.thrust_max), Rd, ex


GROUND_STEP = 1.0   # m, finite-difference step on the height field (ground_reference)


def ground_reference(ref: dict, ground, step: float = GROUND_STEP) -> dict:
    """References above the ground (``path.altitude_reference: terrain``): z_d = h(x_d, y_d)
    + z, with h the ground height under the commanded (x, y).

    Time derivatives by the chain rule, dh/dt = grad h . v, d2h/dt2 = grad h . a +
    v^T H v, with the gradient and the Hessian H of ``ground.height`` (anything with
    ``height(xy (..., 2)) -> (...)`` metres) by central differences ``step`` m apart.

    ref : the dict of :func:`slot_reference` ((T, N, 3) position, velocity,
        acceleration); returns a new dict with those three replaced, the rest shared.
    """
    p, v, a = ref["position"], ref["velocity"], ref["acceleration"]
    xy = p[..., :2]
    ex, ey = np.array([step, 0.0]), np.array([0.0, step])
    h = ground.height(xy)
    hxp, hxm = ground.height(xy + ex), ground.height(xy - ex)
    hyp, hym = ground.height(xy + ey), ground.height(xy - ey)
    gx, gy = (hxp - hxm) / (2 * step), (hyp - hym) / (2 * step)
    hxx, hyy = (hxp - 2 * h + hxm) / step ** 2, (hyp - 2 * h + hym) / step ** 2
    hxy = (ground.height(xy + ex + ey) - ground.height(xy + ex - ey) - ground.height(xy - ex + ey)
           + ground.height(xy - ex - ey)) / (4 * step ** 2)
    vx, vy = v[..., 0], v[..., 1]
    out = dict(ref)
    out["position"], out["velocity"], out["acceleration"] = p.copy(), v.copy(), a.copy()
    out["position"][..., 2] += h
    out["velocity"][..., 2] += gx * vx + gy * vy
    out["acceleration"][..., 2] += (gx * a[..., 0] + gy * a[..., 1]
                                    + hxx * vx * vx + 2 * hxy * vx * vy + hyy * vy * vy)
    return out
