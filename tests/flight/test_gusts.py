"""Discrete gusts and wind shear: the MIL-F-8785C formulas written out here, frozen-field
advection, seeding, and the quadrotor's tracking error under gusts."""

import numpy as np
import pytest

from swarmgen.config import ConfigError, TrajectoryConfig, from_dict
from swarmgen.config.trajectory import QuadrotorConfig, WindConfig
from swarmgen.flight.wind import mean_wind, wind_field
from tests.support import requires_module

U = 6.0


def _field(seed=0, **kw):
    cfg = WindConfig(mean=(U, 0.0, 0.0), **kw)
    return cfg, wind_field(cfg, 50.0, 200.0, 60.0, np.random.default_rng(seed))


def test_defaults_off_and_config_errors():
    w = WindConfig()
    assert w.gusts == 0 and w.shear == "none"
    for bad, word in (({"gusts": 2}, "mean"), ({"gusts": -1}, "gusts"), ({"shear": "cubic"}, "shear"),
                      ({"gust_length": [0, 1, 1]}, "gust_length"), ({"roughness": 0.0}, "roughness")):
        with pytest.raises(ConfigError, match=word):
            from_dict(WindConfig, bad)


def test_gust_profile_is_the_one_minus_cosine_formula():
    vm, dm = np.array([3.5, 2.0, 1.5]), np.array([60.0, 40.0, 20.0])
    cfg, f = _field(gusts=1, gust_amplitude=tuple(vm), gust_length=tuple(dm))
    tk = f.gusts.onsets[0]
    assert 0.0 <= tk <= 60.0
    x = np.array([20.0, 5.0, 50.0])
    t = np.linspace(tk - 10.0, tk + 40.0, 5001)
    got = f(t, np.broadcast_to(x, (t.size, 3))) - np.array([U, 0.0, 0.0])
    s = U * (t - tk) - x[0]                     # distance the front has travelled past x
    for c in range(3):                          # wind along +x: u = +x, v = +y, w = +z
        truth = np.where((s >= 0) & (s <= 2 * dm[c]), vm[c] / 2 * (1 - np.cos(np.pi * s / dm[c])), 0.0)
        np.testing.assert_allclose(got[:, c], truth, atol=1e-12)
        assert got[:, c].max() == pytest.approx(vm[c], rel=1e-4)     # peak v_m at s = d_m (sampled)


def test_gusts_are_frozen_in_the_air_and_seeded():
    cfg, f = _field(seed=4, gusts=5, turbulence="moderate")
    t = np.linspace(0.0, 60.0, 3001)
    a = f(t, np.broadcast_to([0.0, 10.0, 50.0], (t.size, 3)))
    b = f(t + 50.0 / U, np.broadcast_to([50.0, 10.0, 50.0], (t.size, 3)))    # 50 m downwind, 50 / U s later
    np.testing.assert_allclose(a, b, atol=1e-9)
    _, g = _field(seed=4, gusts=5, turbulence="moderate")
    np.testing.assert_array_equal(g.gusts.onsets, f.gusts.onsets)
    _, h = _field(seed=5, gusts=5, turbulence="moderate")
    assert not np.allclose(h.gusts.onsets, f.gusts.onsets)
    assert np.all(np.diff(f.gusts.onsets) >= 0) and f.gusts.onsets.min() >= 0 and f.gusts.onsets.max() <= 60.0
    # the gusts come after the turbulence's draws: the turbulence is the same without them
    _, calm = _field(seed=4, turbulence="moderate")
    x = np.broadcast_to([0.0, 10.0, 50.0], (t.size, 3))
    np.testing.assert_allclose(f(t, x) - f.gusts(t, x), calm(t, x), atol=1e-12)


def test_shear_profiles():
    z = np.array([0.01, 1.0, 6.096, 20.0, 50.0, 120.0])
    log = WindConfig(mean=(5.0, 2.0, 0.5), shear="log")
    z0, zr = 0.15 * 0.3048, 20 * 0.3048
    f = np.log(np.maximum(z, z0) / z0) / np.log(zr / z0)
    np.testing.assert_allclose(mean_wind(log, z), np.stack([5 * f, 2 * f, np.full_like(z, 0.5)], -1), rtol=1e-12)
    pw = WindConfig(mean=(5.0, 0.0, 0.0), shear="power", shear_height=10.0, shear_exponent=1 / 7)
    np.testing.assert_allclose(mean_wind(pw, z)[:, 0], 5 * (z / 10.0) ** (1 / 7), rtol=1e-12)
    field = wind_field(pw, 50.0, 100.0, 10.0, np.random.default_rng(0))
    pts = np.stack([np.zeros_like(z), np.zeros_like(z), z], -1)
    np.testing.assert_allclose(field(0.0, pts)[:, 0], 5 * (z / 10.0) ** (1 / 7), rtol=1e-12)
    np.testing.assert_array_equal(mean_wind(WindConfig(mean=(3.0, 0, 0)), 50.0), [3.0, 0.0, 0.0])


mujoco = requires_module("mujoco", "the quadrotor physics is MuJoCo's: pip install 'swarmgen[render]'")


def test_tracking_error_under_gusts():
    from swarmgen.flight.dynamics import _simulate

    def flight(gusts):
        # against the drones' first stretch (+x): they fly into the fronts
        wind = WindConfig(mean=(-5.0, 0.0, 0.0), turbulence="moderate", gusts=gusts, gust_amplitude=(3.5, 3.5, 3.0))
        cfg = TrajectoryConfig(drones=6, frames=100, duration=8.0, dynamics="quadrotor",
                               quadrotor=QuadrotorConfig(wind=wind))
        return _simulate(cfg, 21)

    calm, gusty = flight(0), flight(2)
    # the gusts reached the drones: the wind they felt differs by up to about v_m
    assert np.linalg.norm(gusty.wind - calm.wind, axis=-1).max() > 3.0
    e = np.linalg.norm(gusty.position - gusty.ref_position, axis=-1)
    # (measured 0.14 m RMS, 0.23 m max with gusts; 0.08 / 0.15 m without)
    assert np.sqrt(np.mean(e ** 2)) < 0.5          # the issue asks < 1.5 m RMS at 5 m/s moderate turbulence
    assert e.max() < 1.0
    e0 = np.linalg.norm(calm.position - calm.ref_position, axis=-1)
    assert e.max() > e0.max()                       # and they did push the drones
