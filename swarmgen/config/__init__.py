"""Typed configuration dataclasses, YAML loading and user-facing errors."""

from .base import ConfigError, SwarmgenError, from_dict, load_yaml, require, to_dict, to_json
from .conditions import DEFAULT_CONDITIONS, ConditionSpec
from .dataset import DatasetConfig, rng_for
from .labels import LabelConfig
from .render import RenderConfig
from .scene import ClassSpec, NeighborhoodConfig, SceneConfig, SunConfig, TerrainConfig
from .traffic import TRAFFIC_MODES, TrafficConfig
from .train import CommConfig, DataConfig, ModelConfig, TrainConfig
from .trajectory import (
    AttitudeConfig,
    CameraConfig,
    FormationConfig,
    JitterConfig,
    PathConfig,
    QuadrotorConfig,
    SensorConfig,
    SwarmConfig,
    TrajectoryConfig,
    WindConfig,
)

__all__ = [
    "AttitudeConfig", "CommConfig", "ConditionSpec", "DEFAULT_CONDITIONS", "CameraConfig", "DataConfig", "ModelConfig", "TrainConfig", "DatasetConfig", "rng_for", "ClassSpec", "ConfigError", "FormationConfig",
    "JitterConfig", "NeighborhoodConfig", "PathConfig", "RenderConfig", "SceneConfig",
    "SunConfig", "SwarmgenError", "TrajectoryConfig", "from_dict", "load_yaml", "require",
    "to_dict", "to_json", "TRAFFIC_MODES", "TrafficConfig", "LabelConfig",
    "TerrainConfig", "QuadrotorConfig", "SensorConfig", "SwarmConfig", "WindConfig",
]
