"""data.comm.position_error: the training config selects CommModel's GNSS position error."""

import pytest

from swarmgen.config import ConfigError
from swarmgen.config.train import CommConfig, TrainConfig
from swarmgen.train.loop import comm_model


def _cfg(**comm):
    from dataclasses import replace

    cfg = TrainConfig()
    return replace(cfg, data=replace(cfg.data, comm=CommConfig(**comm)))


def test_gnss_position_error_reaches_the_comm_model():
    model = comm_model(_cfg(position_error="gnss", latency=1))
    assert model.position_error == "gnss" and model.requires == ("gnss",)
    # gnss alone is an effect: the loader must run a CommModel for it
    assert comm_model(_cfg(position_error="gnss")).position_error == "gnss"
    assert comm_model(_cfg()) is None
    assert comm_model(_cfg(xyz_std=0.2)).position_error == "gaussian"


@pytest.mark.parametrize("kw, words", [({"position_error": "rtk"}, "gaussian or gnss"),
                                       ({"position_error": "gnss", "xyz_std": 0.1}, "xyz_std and xyz_bias to 0")])
def test_bad_position_error_is_one_line(kw, words):
    with pytest.raises(ConfigError) as e:
        CommConfig(**kw)
    assert words in str(e.value) and "\n" not in str(e.value)
