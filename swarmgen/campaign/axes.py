"""The axes a campaign varies: named axes and dotted config paths, their value types.

An axis turns one value from a campaign file into settings of the run's
:class:`~swarmgen.config.DatasetConfig`.  Named axes (:data:`AXES`) are short names
for common fields (``drones``, ``altitude``, ``resolution`` ...); any dotted path to a
field under ``scene.``, ``trajectory.`` or ``render.`` is an axis too
(``trajectory.path.period``, ``scene.neighborhood.cars_per_road_km``).

Every value is converted to the type of the field it sets and kept in a canonical
JSON form (an integer for a float field becomes a float, a number for a pair-valued
field becomes the pair), so two spellings of the same value give the same run id.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass
from typing import Any, Callable

from ..config import TRAFFIC_MODES, ConfigError, DatasetConfig, to_dict
from ..config.base import convert
from ..config.trajectory import SWARM_MODES

ROOTS = ("scene", "trajectory", "render")


@dataclass(frozen=True)
class Axis:
    """One named axis: the config fields it sets.

    ``paths`` are dotted paths under DatasetConfig.  With ``split`` a pair value goes
    to ``paths[0]`` and ``paths[1]`` (``resolution: [w, h]``); with ``scalar_pair`` a
    single number means the same number for both entries of the pair.  An axis with no
    paths (``replica``) changes nothing but the run id, and so the run's seed.
    ``prepare(value, where)``, if given, checks or rewrites a raw value first.
    """

    name: str
    help: str
    paths: tuple[str, ...] = ()
    scalar_pair: bool = False
    split: bool = False
    prepare: Callable[[Any, str], Any] | None = None


def _traffic_mode(value: Any, where: str) -> Any:
    if _is_number(value):
        raise ConfigError(f"{where}: traffic is the traffic mode (moving, parked or none), got the number "
                          f"{value!r}; vary traffic_density for cars per km of road")
    if value not in TRAFFIC_MODES:
        raise ConfigError(f"{where}: unknown traffic mode {value!r}; valid: {', '.join(TRAFFIC_MODES)}")
    return value


def _swarm_mode(value: Any, where: str) -> Any:
    if value not in SWARM_MODES:
        raise ConfigError(f"{where}: unknown swarm mode {value!r}; valid: {', '.join(SWARM_MODES)}")
    return value


def _visibility(value: Any, where: str) -> Any:
    if _is_number(value) and value == float("inf"):
        return "inf"  # YAML .inf: kept as the string, configs stay JSON
    if not ((_is_number(value) and 0 < value < float("inf")) or value == "inf"):
        raise ConfigError(f"{where}: visibility must be metres > 0 or inf, got {value!r}")
    return value


AXES: dict[str, Axis] = {a.name: a for a in (
    Axis("scene_seed", "seed of the procedural scene (integer >= 0)", ("scene.seed",)),
    Axis("generator", "scene generator (district): neighborhood, downtown or rural", ("scene.generator",)),
    Axis("relief", "terrain relief in metres under the neighbourhood (0 = flat)", ("scene.terrain.relief",)),
    Axis("dynamics", "flight model: kinematic (the paper's) or quadrotor (MuJoCo)", ("trajectory.dynamics",)),
    Axis("swarm", "swarm mode: grid (the paper's rotating grid), independent or leader_follower",
         ("trajectory.swarm.mode",), prepare=_swarm_mode),
    Axis("scene_size", "map extent in metres: a number (square) or [x, y]",
         ("scene.neighborhood.size",), scalar_pair=True),
    Axis("traffic", "traffic mode: moving, parked or none", ("scene.traffic.mode",), prepare=_traffic_mode),
    Axis("traffic_density", "in-lane cars per km of road", ("scene.neighborhood.cars_per_road_km",)),
    Axis("condition", "name of a condition in the scene's table (time of day, sky, atmosphere): clear_noon, "
         "clear_morning, clear_sunset, overcast, hazy, foggy, or one the scene spec adds", ("scene.condition",)),
    Axis("visibility", "metres (or inf), overriding the condition's visibility", ("scene.visibility",),
         prepare=_visibility),
    Axis("sun_elevation", "sun elevation in degrees (0, 90], overriding the condition's", ("scene.sun_elevation",)),
    Axis("sun_azimuth", "sun azimuth in degrees clockwise from north, overriding the condition's",
         ("scene.sun_azimuth",)),
    Axis("trees_per_lot", "garden trees per lot, [low, high] (or one integer for both)",
         ("scene.neighborhood.trees_per_lot",), scalar_pair=True),
    Axis("drones", "number of drones in the formation", ("trajectory.drones",)),
    Axis("frames", "frames in the flight", ("trajectory.frames",)),
    Axis("duration", "seconds of flight covered by the frames", ("trajectory.duration",)),
    Axis("spacing", "grid spacing in metres: [along x, along y] or one number for both",
         ("trajectory.formation.spacing",), scalar_pair=True),
    Axis("altitude", "mean altitude of the formation centre in metres", ("trajectory.path.altitude",)),
    Axis("amplitude", "half-extent of the figure-8 in metres: a number or [x, y]",
         ("trajectory.path.amplitude",), scalar_pair=True),
    Axis("pitch", "camera pitch sweep in degrees (negative = down): [low, high] or one number (fixed)",
         ("trajectory.attitude.pitch_range",), scalar_pair=True),
    Axis("resolution", "image size in pixels: [width, height] or one number (square)",
         ("trajectory.camera.width", "trajectory.camera.height"), scalar_pair=True, split=True),
    Axis("fov", "horizontal field of view in degrees", ("trajectory.camera.fov",)),
    Axis("replica", "repeat number (integer >= 0): another flight (seed) with otherwise equal parameters"),
)}


def valid_axes_text() -> str:
    return (f"valid axes: {', '.join(sorted(AXES))}, or a dotted config path such as "
            "trajectory.path.period or scene.neighborhood.cars_per_road_km")


def field_type(path: str) -> Any:
    """The type hint of the DatasetConfig field at dotted ``path``; ConfigError if none."""
    parts = path.split(".")
    if parts[0] not in ROOTS:
        raise ConfigError(f"unknown axis {path!r}; {valid_axes_text()}")
    tp: Any = DatasetConfig
    where = []
    for i, p in enumerate(parts):
        if not dataclasses.is_dataclass(tp):
            raise ConfigError(f"unknown axis {path!r}: {'.'.join(where)} has no sub-keys; {valid_axes_text()}")
        hints = typing.get_type_hints(tp)
        fields = {f.name: f for f in dataclasses.fields(tp) if f.init}
        if p not in fields:
            at = ".".join(where) or "the config"
            raise ConfigError(f"unknown axis {path!r}: {at} has no key {p!r}; valid keys there: {', '.join(fields)}")
        tp = hints[p]
        where.append(p)
        if i < len(parts) - 1 and not dataclasses.is_dataclass(tp):
            # a field that also takes a shorthand (``traffic: moving``), typed as a union or Any:
            # its sub-keys are those of the dataclass in the union or of its default
            tp = next((a for a in typing.get_args(tp) if dataclasses.is_dataclass(a)), None) or \
                (fields[p].default_factory if dataclasses.is_dataclass(fields[p].default_factory) else tp)
    return tp


def resolve(name: str) -> Axis:
    """The axis called ``name`` (named, or a dotted config path); ConfigError if unknown."""
    if name in AXES:
        return AXES[name]
    if isinstance(name, str) and "." in name:
        if name == "render.gl":
            raise ConfigError("axis 'render.gl' cannot vary: the GL platform does not change the arrays")
        field_type(name)
        return Axis(name, f"config field {name}", (name,))
    if name == "seed":
        raise ConfigError("axis 'seed' cannot vary: run seeds derive from the campaign seed and the run id; "
                          "vary replica (another flight) or scene_seed (another scene) instead")
    raise ConfigError(f"unknown axis {name!r}; {valid_axes_text()}")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def canonical(axis: Axis, value: Any, where: str) -> Any:
    """``value`` converted to the type of the field(s) ``axis`` sets, in plain JSON form."""
    if axis.prepare is not None:
        value = axis.prepare(value, where)
    if not axis.paths:  # replica
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ConfigError(f"{where}: {axis.name} must be an integer >= 0, got {value!r}")
        return value
    if axis.scalar_pair and _is_number(value):
        value = [value, value]
    if axis.split:
        if not isinstance(value, (list, tuple)) or len(value) != len(axis.paths):
            raise ConfigError(f"{where}: {axis.name} must be a list of {len(axis.paths)} values "
                              f"or one number, got {value!r}")
        return [to_dict(convert(v, field_type(p), f"{where}[{i}]"))
                for i, (v, p) in enumerate(zip(value, axis.paths))]
    return to_dict(convert(value, field_type(axis.paths[0]), where))


def assignments(axis: Axis, value: Any) -> dict[str, Any]:
    """Dotted path -> plain value of a canonical ``value`` of ``axis``."""
    if axis.split:
        return dict(zip(axis.paths, value))
    return {p: value for p in axis.paths}


def set_path(config: dict, path: str, value: Any) -> None:
    """Set ``config[a][b][c] = value`` for ``path`` ``"a.b.c"`` (a plain config dict)."""
    *head, last = path.split(".")
    node = config
    for p in head:
        node = node[p]
    node[last] = value
