"""Swarm modes independent and leader_follower: separation, lag, determinism, slicing.

Truths are computed here: the follower lag by integrating lag r' = slot - r with an
ODE solver from the path formula of path.py; derivatives by finite differences."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from swarmgen.config import ConfigError, SwarmConfig, SwarmgenError, TrajectoryConfig, from_dict, rng_for
from swarmgen.config.trajectory import QuadrotorConfig
from swarmgen.flight import plan_flight
from swarmgen.flight.control import slot_reference
from swarmgen.flight.path import centre_path, centre_velocity
from swarmgen.flight.plan import plan_at_times
from swarmgen.flight.swarm import swarm_reference
from tests.support import requires_module

IND = TrajectoryConfig(drones=12, swarm=SwarmConfig(mode="independent"))
LF = TrajectoryConfig(drones=9, swarm=SwarmConfig(mode="leader_follower", lag=1.5))


def _pairwise_min(p):
    d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1)
    n = p.shape[1]
    d[:, np.arange(n), np.arange(n)] = np.inf
    return d.min()


def test_config_errors_and_default_is_grid():
    assert TrajectoryConfig().swarm.mode == "grid"
    for bad, word in (({"mode": "flock"}, "swarm.mode"), ({"region": [0, 0, -1, 5]}, "region"),
                      ({"lag": 0.0}, "lag"), ({"period_range": [0.0, 3.0]}, "period_range")):
        with pytest.raises(ConfigError, match=word):
            from_dict(TrajectoryConfig, {"swarm": bad})


def test_independent_separation_at_dense_times_and_region():
    sw = IND.swarm
    t = np.arange(0.0, IND.duration, 0.004)                    # 7500 samples, 4 ms apart
    p = plan_at_times(IND, rng_for(5, "flight"), t).positions   # jittered kinematic poses
    assert _pairwise_min(p) >= sw.min_separation
    ref = swarm_reference(t, IND, seed=123)["position"]
    assert _pairwise_min(ref) >= sw.min_separation + 2 * np.linalg.norm(IND.jitter.position)
    x0, y0, x1, y1 = sw.region
    assert ref[..., 0].min() >= x0 and ref[..., 0].max() <= x1
    assert ref[..., 1].min() >= y0 and ref[..., 1].max() <= y1
    assert ref[..., 2].min() >= sw.altitude_range[0] and ref[..., 2].max() <= sw.altitude_range[1]
    v = swarm_reference(t, IND, seed=123)["velocity"]
    assert np.hypot(v[..., 0], v[..., 1]).min() >= sw.min_speed * 0.99
    # the drones really fly apart: not one path shifted
    assert np.ptp(ref[:, :, 0], axis=0).min() > 20.0
    assert not np.allclose(ref[:, 0], ref[:, 1] - ref[0, 1] + ref[0, 0], atol=5.0)


def test_crowded_independent_flight_is_a_one_line_error():
    cfg = replace(IND, drones=30, swarm=SwarmConfig(mode="independent", region=(-10, -10, 10, 10),
                                                    altitude_range=(40, 45), min_separation=8.0))
    with pytest.raises(SwarmgenError, match="swarm.region") as e:
        plan_flight(cfg, rng_for(0, "flight"), frames=slice(0, 1))
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("cfg", [IND, LF], ids=["independent", "leader_follower"])
def test_deterministic_per_seed_and_identical_for_any_slicing(cfg):
    full = plan_flight(cfg, rng_for(3, "flight"))
    parts = [plan_flight(cfg, rng_for(3, "flight"), frames=slice(a, b)) for a, b in ((0, 333), (333, 1000), (1000, None))]
    for name in ("positions", "rotations", "attitude"):
        np.testing.assert_array_equal(np.concatenate([getattr(p, name) for p in parts]), getattr(full, name))
    again = plan_flight(cfg, rng_for(3, "flight"))
    np.testing.assert_array_equal(again.world_from_camera, full.world_from_camera)
    other = plan_flight(cfg, rng_for(4, "flight"))
    assert not np.array_equal(other.positions, full.positions)        # jitter (and paths) per seed
    t = full.times[[5, 700]]
    at = plan_at_times(cfg, rng_for(3, "flight"), t)
    np.testing.assert_allclose(at.world_from_camera, full.world_from_camera[[5, 700]], atol=1e-9)


def test_independent_paths_depend_on_the_seed_only():
    a = swarm_reference(np.linspace(0, 30, 50), IND, seed=1)["position"]
    b = swarm_reference(np.linspace(0, 30, 50), IND, seed=2)["position"]
    assert np.abs(a - b).max() > 10.0
    np.testing.assert_array_equal(a, swarm_reference(np.linspace(0, 30, 50), IND, seed=1)["position"])


@pytest.mark.parametrize("cfg", [IND, LF], ids=["independent", "leader_follower"])
def test_reference_derivatives_match_finite_differences(cfg):
    q = replace(cfg, dynamics="quadrotor")
    s = q.quadrotor.time_scale
    t = np.arange(0.0, 80.0, 0.01)
    r = slot_reference(t, q, seed=9)
    # the quadrotor's reference is the kinematic one on the slowed clock
    np.testing.assert_allclose(r["position"], swarm_reference(t / s, cfg, seed=9)["position"], atol=1e-12)
    h = t[1] - t[0]
    fd = lambda x: (x[2:] - x[:-2]) / (2 * h)
    np.testing.assert_allclose(r["velocity"][1:-1], fd(r["position"]), atol=2e-4)
    np.testing.assert_allclose(r["acceleration"][1:-1], fd(r["velocity"]), atol=2e-4)
    np.testing.assert_allclose(r["yaw_rate"][1:-1], fd(r["yaw"]), atol=2e-3)


def _slot_truth(tau, cfg):
    """Follower targets from path.py alone: p + Rz(heading) (-row sy, -col sx)."""
    p = centre_path(tau, cfg.path)
    v = centre_velocity(tau, cfg.path)
    psi = np.arctan2(v[:, 1], v[:, 0])
    cols = int(np.ceil(np.sqrt(cfg.drones)))
    i = np.arange(cfg.drones)
    f, left = -(i // cols) * cfg.formation.spacing[1], -(i % cols) * cfg.formation.spacing[0]
    c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]
    out = np.repeat(p[:, None], cfg.drones, 1)
    out[..., 0] += c * f - s * left
    out[..., 1] += s * f + c * left
    return out


def test_followers_lag_matches_the_time_constant():
    cfg, lag = LF, LF.swarm.lag
    t0 = -25.0 * lag                       # start long before: exp(-25) of the start is left
    tau = np.linspace(0.0, 30.0, 601)
    sol = solve_ivp(lambda t, r: (_slot_truth(np.array([t]), cfg)[0].ravel() - r) / lag, (t0, 30.0),
                    _slot_truth(np.array([t0]), cfg)[0].ravel(), t_eval=tau, rtol=1e-10, atol=1e-8, max_step=0.05)
    truth = sol.y.T.reshape(tau.size, cfg.drones, 3)
    ref = swarm_reference(tau, cfg)["position"]
    np.testing.assert_allclose(ref[:, 0], centre_path(tau, cfg.path), atol=1e-9)   # the leader flies the path
    np.testing.assert_allclose(ref[:, 1:], truth[:, 1:], atol=1e-6)                  # lagged followers
    # the formation reacts: the followers are metres from the rigid slot in the turns
    rigid = _slot_truth(tau, cfg)
    assert np.linalg.norm(ref[:, 1:] - rigid[:, 1:], axis=-1).max() > 5.0
    # a shorter time constant follows the rigid slot more closely
    quick = replace(cfg, swarm=replace(cfg.swarm, lag=0.3))
    err = lambda c: np.linalg.norm(swarm_reference(tau, c)["position"][:, 1:] - rigid[:, 1:], axis=-1).mean()
    assert err(quick) < 0.4 * err(cfg)


def test_leader_follower_separation_check():
    t = np.arange(0.0, LF.duration, 0.004)
    ref = swarm_reference(t, LF)["position"]
    assert _pairwise_min(ref) >= LF.swarm.min_separation
    slow = replace(LF, swarm=replace(LF.swarm, lag=6.0))
    with pytest.raises(SwarmgenError, match="swarm.lag") as e:
        plan_flight(slow, rng_for(0, "flight"), frames=slice(0, 2))
    assert "\n" not in str(e.value)


mujoco = requires_module("mujoco", "the quadrotor physics is MuJoCo's: pip install 'swarmgen[render]'")


@pytest.mark.parametrize("mode", ["independent", "leader_follower"])
def test_quadrotor_flies_the_swarm_modes(mode):
    from swarmgen.flight.dynamics import simulate

    cfg = TrajectoryConfig(drones=6, frames=100, duration=10.0, dynamics="quadrotor",
                           swarm=SwarmConfig(mode=mode), quadrotor=QuadrotorConfig())
    seed = 77
    f = simulate(cfg, seed)
    ref = slot_reference(f.times, cfg, seed)
    np.testing.assert_array_equal(f.ref_position, ref["position"])
    e = np.linalg.norm(f.position - f.ref_position, axis=-1)
    assert np.sqrt(np.mean(e ** 2)) < 0.3 and e.max() < 1.0
    assert _pairwise_min(f.position) >= cfg.swarm.min_separation - 2 * e.max()
    # poses through plan_flight: the simulated bodies, sliced identically
    full = plan_flight(cfg, rng_for(1, "flight"))
    part = plan_flight(cfg, rng_for(1, "flight"), frames=slice(40, 60))
    np.testing.assert_array_equal(part.world_from_camera, full.world_from_camera[40:60])


def test_campaign_swarm_axis():
    from swarmgen.campaign.axes import assignments, canonical, resolve

    axis = resolve("swarm")
    assert assignments(axis, canonical(axis, "independent", "axes.swarm")) == {"trajectory.swarm.mode": "independent"}
    with pytest.raises(ConfigError, match="swarm mode"):
        canonical(axis, "flock", "axes.swarm")


@pytest.mark.parametrize("name", ["independent_quadrotor.yaml", "leader_follower_gusts.yaml"])
def test_example_trajectories_fly(name):
    from pathlib import Path

    from swarmgen.config import load_yaml

    cfg = load_yaml(TrajectoryConfig, Path(__file__).resolve().parents[2] / "trajectories" / name)
    assert cfg.dynamics == "quadrotor" and cfg.swarm.mode != "grid"
    short = replace(cfg, frames=20, duration=2.0)
    p = plan_flight(short, rng_for(0, "flight"))
    assert np.isfinite(p.world_from_camera).all()
    assert _pairwise_min(p.positions) >= cfg.swarm.min_separation - 0.5
