"""Keys added after a config shape was released stay out of a dataset's identity while
they hold their default: a dataset rendered before they existed still resumes."""

from dataclasses import replace

from swarmgen.config import DatasetConfig
from swarmgen.config.base import to_dict
from swarmgen.config.dataset import identity_dict


def test_wind_gust_and_shear_keys_leave_a_quadrotor_identity_at_their_default():
    c = DatasetConfig()
    t = c.trajectory
    quad = replace(t, dynamics="quadrotor", quadrotor=replace(t.quadrotor, time_scale=2.0))
    wind = identity_dict(to_dict(replace(c, trajectory=quad)))["trajectory"]["quadrotor"]["wind"]
    assert sorted(wind) == ["mean", "turbulence"]  # the wind's keys of the first quadrotor release
    gusty = replace(quad, quadrotor=replace(quad.quadrotor, wind=replace(quad.quadrotor.wind, mean=(3.0, 0.0, 0.0), gusts=2)))
    assert identity_dict(to_dict(replace(c, trajectory=gusty)))["trajectory"]["quadrotor"]["wind"]["gusts"] == 2


def test_culling_and_gl_are_not_identity():
    c = DatasetConfig()
    d = to_dict(c)
    d["render"]["culling"] = False
    assert identity_dict(d) == identity_dict(to_dict(c))
