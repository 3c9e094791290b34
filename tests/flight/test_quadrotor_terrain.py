"""Quadrotor flight above the terrain (path.altitude_reference: terrain)."""

from dataclasses import replace

import numpy as np
import pytest

from swarmgen.config import PathConfig, SwarmgenError, TrajectoryConfig, rng_for
from swarmgen.flight import plan_flight
from swarmgen.flight.control import ground_reference, slot_reference
from swarmgen.flight.plan import body_poses
from swarmgen.scene.terrain import FLAT, Terrain
from tests.support import requires_module

mujoco = requires_module("mujoco", "the quadrotor physics is MuJoCo's: pip install 'swarmgen[render]'")

# a 20 m hill and a 10 m hollow under the figure-8 (slopes up to ~0.35)
HILLS = Terrain(centres=np.array([[40.0, 30.0], [-50.0, -40.0]]), sigma=np.array([35.0, 30.0]),
                amp=np.array([20.0, -10.0]), bounds=np.array([-400.0, -400.0, 400.0, 400.0]), fade=60.0)
CFG = TrajectoryConfig(drones=4, frames=120, duration=12.0, dynamics="quadrotor",
                       path=PathConfig(altitude_reference="terrain"))


def test_reference_above_ground_and_its_derivatives():
    t = np.arange(0.0, 36.0, 0.005)
    flat = slot_reference(t, CFG)
    ref = ground_reference(flat, HILLS)
    h = HILLS.height(flat["position"][..., :2])
    np.testing.assert_allclose(ref["position"][..., 2], flat["position"][..., 2] + h, atol=1e-12)
    dt = t[1] - t[0]
    z = ref["position"][..., 2]
    np.testing.assert_allclose(ref["velocity"][1:-1, :, 2], (z[2:] - z[:-2]) / (2 * dt), atol=5e-3)
    np.testing.assert_allclose(ref["acceleration"][1:-1, :, 2], (z[2:] - 2 * z[1:-1] + z[:-2]) / dt ** 2, atol=2e-2)
    np.testing.assert_array_equal(ref["position"][..., :2], flat["position"][..., :2])
    assert np.ptp(h) > 15.0                             # the drones do cross the relief


def test_flight_keeps_its_height_above_the_ground():
    from swarmgen.flight.dynamics import simulate

    f = simulate(CFG, 5, ground=HILLS)
    agl = f.position[..., 2] - HILLS.height(f.position[..., :2])
    cmd = slot_reference(f.times, CFG)["position"][..., 2]           # commanded height above the ground
    assert np.abs(agl - cmd).max() < 0.05                             # measured 6 mm
    assert agl.min() > CFG.path.altitude - CFG.path.altitude_amplitude - 0.3
    # plan_flight / body_poses give the same simulated bodies; without ground: one-line error
    p = plan_flight(CFG, rng_for(2, "flight"), frames=slice(10, 30), ground=HILLS)
    Tb = body_poses(CFG, rng_for(2, "flight"), frames=slice(10, 30), ground=HILLS)
    np.testing.assert_allclose(p.positions, Tb[..., :3, 3], atol=1e-12)
    agl_frames = p.positions[..., 2] - HILLS.height(p.positions[..., :2])
    assert agl_frames.min() > CFG.path.altitude - CFG.path.altitude_amplitude - 0.3
    with pytest.raises(SwarmgenError, match="ground") as e:
        plan_flight(CFG, rng_for(2, "flight"), frames=slice(0, 1))
    assert "\n" not in str(e.value)


def test_flat_ground_flies_the_datum_flight():
    from swarmgen.flight.dynamics import _simulate, simulate

    short = replace(CFG, frames=30, duration=3.0)
    datum = _simulate(replace(short, path=PathConfig()), 8)
    over_flat = simulate(short, 8, ground=FLAT)
    np.testing.assert_array_equal(over_flat.position, datum.position)
    np.testing.assert_array_equal(over_flat.quaternion, datum.quaternion)
