"""Physical flight: truths from Newton, first-order systems and geometry, not from the code."""

import hashlib
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from swarmgen.config import ConfigError, FormationConfig, PathConfig, TrajectoryConfig, from_dict
from swarmgen.config.trajectory import QuadrotorConfig, WindConfig
from swarmgen.flight import plan_flight
from swarmgen.flight.control import slot_reference
from swarmgen.flight.dynamics import _simulate, build_model, motor_response, quat_to_matrix
from swarmgen.flight.formation import formation_positions, grid_angle, grid_offsets, grid_shape
from swarmgen.flight.path import centre_path
from tests.support import requires_module

mujoco = requires_module("mujoco", "the quadrotor physics is MuJoCo's: pip install 'swarmgen[render]'")
G = 9.81
NO_DRAG = dict(drag_linear=(0.0, 0.0, 0.0), drag_quadratic=(0.0, 0.0, 0.0))


def _cfg(drones=4, duration=5.0, frames=50, **quad):
    return TrajectoryConfig(drones=drones, duration=duration, frames=frames, dynamics="quadrotor",
                            quadrotor=QuadrotorConfig(**quad))


def _const_reference(n, accel, p0=(0.0, 0.0, 50.0), yaw=0.3):
    """p = p0 + a t^2 / 2 for every drone (constant acceleration from rest)."""
    a = np.asarray(accel, np.float64)

    def ref(t):
        T = t.size
        tt = t[:, None, None]
        return {"position": np.broadcast_to(np.asarray(p0) + 0.5 * a * tt ** 2, (T, n, 3)).copy(),
                "velocity": np.broadcast_to(a * tt, (T, n, 3)).copy(),
                "acceleration": np.broadcast_to(a, (T, n, 3)).copy(),
                "yaw": np.full(T, yaw), "yaw_rate": np.zeros(T), "pitch": np.full(T, -60.0)}
    return ref


def test_default_is_kinematic_and_config_errors():
    assert TrajectoryConfig().dynamics == "kinematic"
    for bad, word in (({"dynamics": "rocket"}, "dynamics"),
                      ({"quadrotor": {"rate": 100.0}}, "rate"),
                      ({"quadrotor": {"thrust_max": 1.0}}, "thrust_max"),
                      ({"quadrotor": {"camera": "helmet"}}, "camera"),
                      ({"swarm": {"mode": "flock"}}, "swarm.mode"),
                      ({"quadrotor": {"wind": {"turbulence": "moderate"}}}, "mean")):
        with pytest.raises(ConfigError, match=word):
            from_dict(TrajectoryConfig, bad)


def test_reference_derivatives_match_the_kinematic_closed_forms():
    cfg = TrajectoryConfig(drones=6, dynamics="quadrotor")
    s = cfg.quadrotor.time_scale
    t = np.linspace(0.0, 80.0, 4001)
    ref = slot_reference(t, cfg)
    rows, cols = grid_shape(6)
    truth = formation_positions(centre_path(t / s, cfg.path), grid_angle(t / s, cfg.formation),
                                grid_offsets(6, rows, cols, cfg.formation.spacing))
    np.testing.assert_allclose(ref["position"], truth, atol=1e-9)
    h = t[1] - t[0]
    v_fd = (truth[2:] - truth[:-2]) / (2 * h)
    a_fd = (truth[2:] - 2 * truth[1:-1] + truth[:-2]) / h ** 2
    np.testing.assert_allclose(ref["velocity"][1:-1], v_fd, atol=2e-4)
    np.testing.assert_allclose(ref["acceleration"][1:-1], a_fd, atol=2e-4)
    yaw_fd = (ref["yaw"][2:] - ref["yaw"][:-2]) / (2 * h)
    np.testing.assert_allclose(ref["yaw_rate"][1:-1], yaw_fd, atol=1e-4)


def test_hover_thrust_is_weight_and_body_level():
    # zero amplitudes and no rotation: the slot is a fixed point
    cfg = replace(_cfg(duration=3.0), path=PathConfig(amplitude=(0.0, 0.0), altitude_amplitude=0.0),
                  formation=FormationConfig(rotation_rate=0.0))
    f = _simulate(cfg, 0)
    last = f.thrust[-50:]
    np.testing.assert_allclose(last.sum(-1), 1.325 * G, rtol=1e-6)          # total thrust = m g
    R = quat_to_matrix(f.quaternion[-50:])
    assert np.rad2deg(np.arccos(np.clip(R[..., 2, 2], -1, 1))).max() < 1e-4     # level
    assert np.abs(f.position[-1] - f.ref_position[-1]).max() < 1e-6
    np.testing.assert_allclose(f.accel[-50:], np.broadcast_to([0, 0, G], f.accel[-50:].shape), atol=1e-6)


def test_position_step_settles_without_large_overshoot():
    n = 2
    cfg = _cfg(drones=n, duration=8.0 / 3.0)                                    # 8 s physical
    target = np.array([0.0, 0.0, 50.0])
    start = np.array([[-2.0, 0.0, 50.0], [0.0, 2.0, 50.0]])                        # 2 m steps in x and y
    f = _simulate(cfg, 0, reference=_const_reference(n, (0, 0, 0), target), start=start)
    # drone 0 goes x: -2 -> 0, drone 1 goes y: 2 -> 0; overshoot = how far past 0
    overshoot = max(f.position[:, 0, 0].max(), (-f.position[:, 1, 1]).max())
    assert overshoot < 0.1                                                          # < 5 % of the step
    settle = np.linalg.norm(f.position[f.times > 3.0] - target, axis=-1).max()
    assert settle < 0.05
    assert np.linalg.norm(f.position[f.times > 1.5] - target, axis=-1).max() < 1.0   # halfway well before 1.5 s


@pytest.mark.parametrize("accel", [(2.0, 0.0, 0.0), (1.5, -1.0, 1.0), (0.0, 2.5, -2.0)])
def test_tilt_matches_steady_acceleration(accel):
    # Newton: thrust/m = a + g e3, so the body z axis tilts by atan(|a_h| / (g + a_z))
    n = 1
    cfg = _cfg(drones=n, duration=1.5, **NO_DRAG)                                 # 4.5 s physical
    f = _simulate(cfg, 0, reference=_const_reference(n, accel))
    R = quat_to_matrix(f.quaternion[f.times > 3.0])
    tilt = np.rad2deg(np.arccos(np.clip(R[..., 2, 2], -1, 1)))
    ax, ay, az = accel
    expected = np.rad2deg(np.arctan(np.hypot(ax, ay) / (G + az)))
    np.testing.assert_allclose(tilt, expected, atol=0.05)
    # and the specific force the accelerometer reads has magnitude |a + g e3|
    np.testing.assert_allclose(np.linalg.norm(f.accel[f.times > 3.0], axis=-1),
                               np.linalg.norm(np.array(accel) + [0, 0, G]), rtol=2e-3)


def test_motor_lag_is_first_order():
    tau, rate = 0.05, 200.0
    dt = 1.0 / rate
    # the lag alone: a step command reaches 1 - 1/e = 63.2 % after tau, 1 - e^-5 after 5 tau
    T = np.zeros(4)
    for _ in range(round(tau * rate)):
        T = motor_response(T, np.full(4, 10.0), dt, tau)
    np.testing.assert_allclose(T, 10.0 * (1.0 - np.exp(-1.0)), rtol=1e-12)
    # in the closed loop: the recorded thrusts follow dT/dt = (u - T) / tau exactly for the
    # recorded (clipped) commands, whose limits hold
    cfg = _cfg(drones=2, duration=1.0, motor_time_constant=tau, rate=rate)
    f = _simulate(cfg, 0, reference=_const_reference(2, (0, 0, 0)), start=np.array([[-3.0, 0, 50], [0, 3, 50]]))
    u, Tk = f.command[:-1], f.thrust[:-1]
    np.testing.assert_allclose(f.thrust[1:], u + (Tk - u) * np.exp(-dt / tau), rtol=1e-12, atol=1e-12)
    assert f.command.min() >= cfg.quadrotor.thrust_min and f.command.max() <= cfg.quadrotor.thrust_max
    assert np.abs(f.thrust - f.command).max() > 0.1                               # the lag shows
    # and the body feels the lagged thrust: accelerometer z (body) = sum T / m (no drag at rest)
    np.testing.assert_allclose(f.accel[0, :, 2], f.thrust[0].sum(-1) / cfg.quadrotor.mass, rtol=1e-9)


def test_free_fall_and_torque_free_rotation():
    cfg = _cfg(drones=2)
    m = build_model(cfg)
    d = mujoco.MjData(m)
    d.qpos[2], d.qpos[9] = 100.0, 80.0
    d.qvel[0:3] = (3.0, -1.0, 2.0)
    d.qvel[9:12] = (0.5, -0.3, 1.2)                                                  # drone 1 tumbles
    J = np.asarray(cfg.quadrotor.inertia)

    def ang_momentum_world():
        R = quat_to_matrix(d.qpos[10:14].copy())
        return R @ (J * d.qvel[9:12])

    L0, E0 = ang_momentum_world(), 0.5 * np.sum(J * d.qvel[9:12] ** 2)
    T = 2.0
    for _ in range(round(T * 200)):
        mujoco.mj_step(m, d)
    # semi-implicit Euler of z'' = -g: v_n = v0 - g n h, z_n = z0 + v0 n h - g h^2 n (n + 1) / 2
    n, h = round(T * 200), 1.0 / 200
    np.testing.assert_allclose(d.qpos[0:3], [3.0 * T, -T, 100.0 + 2.0 * T - G * h * h * n * (n + 1) / 2], atol=1e-9)
    np.testing.assert_allclose(d.qvel[2], 2.0 - G * T, atol=1e-9)                  # free fall = g
    assert abs(d.qpos[2] - (100.0 + 2.0 * T - 0.5 * G * T * T)) <= G * h * T / 2 + 1e-9   # continuous fall
    # torque-free tumbling: angular momentum (world) and rotational energy conserved
    # (semi-implicit Euler at 200 Hz: to 2 %)
    np.testing.assert_allclose(ang_momentum_world(), L0, rtol=2e-2, atol=1e-4)
    np.testing.assert_allclose(0.5 * np.sum(J * d.qvel[9:12] ** 2), E0, rtol=2e-2)
    # a spin about a principal axis stays exactly constant
    d2 = mujoco.MjData(m)
    d2.qvel[5] = 2.0
    for _ in range(400):
        mujoco.mj_step(m, d2)
    np.testing.assert_allclose(d2.qvel[3:6], [0.0, 0.0, 2.0], atol=1e-12)


def test_tracking_calm_and_windy_and_body_z_along_specific_force():
    calm = _cfg(drones=4, duration=10.0, frames=300)
    f = _simulate(calm, 1)
    rms = np.sqrt(np.mean(np.sum((f.position - f.ref_position) ** 2, -1)))
    assert rms < 0.3
    windy = replace(calm, quadrotor=QuadrotorConfig(wind=WindConfig(mean=(5.0, 0.0, 0.0), turbulence="moderate")))
    fw = _simulate(windy, 1)
    rms_w = np.sqrt(np.mean(np.sum((fw.position - fw.ref_position) ** 2, -1)))
    assert rms < rms_w < 1.5
    # no two drones closer than the formation's 8 m spacing less half a metre
    for fl in (f, fw):
        gap = np.linalg.norm(fl.position[:, :, None] - fl.position[:, None], axis=-1) + 1e9 * np.eye(4)
        assert gap.min() > 7.5
    assert np.std(fw.wind[..., 0]) > 0.2                                           # gusts present
    # body z is parallel to the specific force a + g e3 from the stored frames (finite differences)
    # (level fixed mount: camera = body turned by C, so body z = (R_cam C^T) e_z)
    plan = plan_flight(replace(calm, quadrotor=replace(calm.quadrotor, camera="fixed", mount_pitch=0.0, **NO_DRAG)),
                       np.random.default_rng(0))
    h = plan.times[1] - plan.times[0]
    acc = (plan.positions[2:] - 2 * plan.positions[1:-1] + plan.positions[:-2]) / h ** 2
    sf = acc + [0, 0, G]
    from swarmgen.flight.camera import C_BODY_FROM_CAM  # camera z -> body x; body z = R_cam @ C^T e_z
    body_z = (plan.rotations[1:-1] @ C_BODY_FROM_CAM.T)[..., 2]
    cos = np.sum(sf * body_z, -1) / np.linalg.norm(sf, axis=-1)
    assert np.rad2deg(np.arccos(np.clip(cos, -1, 1))).max() < 3.0


def test_slicing_and_determinism_across_processes():
    cfg = _cfg(drones=3, duration=2.0, frames=40, wind=WindConfig(mean=(3.0, 1.0, 0.0), turbulence="light"))
    full = plan_flight(cfg, np.random.default_rng(7))
    for a, b in ((0, 40), (5, 17), (39, 40)):
        part = plan_flight(cfg, np.random.default_rng(7), frames=slice(a, b))
        for name in ("times", "positions", "rotations", "quaternions", "world_from_camera", "attitude"):
            np.testing.assert_array_equal(getattr(part, name), getattr(full, name)[a:b])
    digest = hashlib.sha256(full.world_from_camera.tobytes()).hexdigest()
    code = ("import numpy as np, hashlib, sys; from swarmgen.flight import plan_flight;"
            "from swarmgen.config import TrajectoryConfig; from swarmgen.config.trajectory import QuadrotorConfig, WindConfig;"
            "cfg = TrajectoryConfig(drones=3, duration=2.0, frames=40, dynamics='quadrotor', quadrotor=QuadrotorConfig("
            "wind=WindConfig(mean=(3.0, 1.0, 0.0), turbulence='light')));"
            "p = plan_flight(cfg, np.random.default_rng(7), frames=slice(int(sys.argv[1]), 40));"
            "print(hashlib.sha256(p.world_from_camera.tobytes()).hexdigest())")
    out = subprocess.run([sys.executable, "-c", code, "0"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == digest
    other = plan_flight(cfg, np.random.default_rng(8))
    assert np.abs(other.positions - full.positions).max() > 1e-3                 # the seed drives the gusts


def test_fixed_mount_and_gimbal_cameras():
    base = _cfg(drones=2, duration=4.0, frames=30)
    gim = plan_flight(base, np.random.default_rng(0))
    ref = slot_reference(gim.times, base)
    hover = replace(base, path=PathConfig(amplitude=(0.0, 0.0), altitude_amplitude=0.0),
                    formation=FormationConfig(rotation_rate=0.0))
    hg = plan_flight(hover, np.random.default_rng(0))
    # gimbal on a level body: optical-axis elevation = commanded pitch
    np.testing.assert_allclose(np.rad2deg(np.arcsin(hg.rotations[..., 2, 2])),
                               np.broadcast_to(ref["pitch"][:, None], (30, 2)), atol=1e-4)
    fixed = plan_flight(replace(base, quadrotor=replace(base.quadrotor, camera="fixed", mount_pitch=-30.0)),
                        np.random.default_rng(0))
    np.testing.assert_array_equal(fixed.positions, gim.positions)
    # both cameras ride the same body and turn about body y = -camera x: R_gim^T R_fixed fixes camera x
    rel = np.einsum("fnji,fnjk->fnik", gim.rotations, fixed.rotations)
    np.testing.assert_allclose(rel[..., 0, 0], 1.0, atol=1e-9)
    # hovering (level body), the fixed camera looks 30 degrees down
    hover = replace(hover, quadrotor=replace(base.quadrotor, camera="fixed", mount_pitch=-30.0))
    h = plan_flight(hover, np.random.default_rng(0))
    np.testing.assert_allclose(np.rad2deg(np.arcsin(h.rotations[-1, :, 2, 2])), -30.0, atol=1e-4)
