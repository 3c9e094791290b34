"""Scene configuration: the procedural neighbourhood and its semantic class table."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from .base import ConfigError, from_dict, require
from .conditions import (
    DEFAULT_CONDITIONS,
    ConditionSpec,
    condition_table,
    visibility_ok,
)
from .traffic import TRAFFIC_MODES, TrafficConfig


@dataclass(frozen=True)
class ClassSpec:
    """One semantic class: integer id (0..254), name and display colour (RGB 0..255)."""

    id: int
    name: str
    color: tuple[int, int, int]

    def __post_init__(self):
        require(0 <= self.id <= 254, f"classes: id {self.id} out of range; use 0..254 (255 is reserved)")
        require(all(0 <= c <= 255 for c in self.color), f"classes.{self.name}: colour values must be 0..255")


DEFAULT_CLASSES = (
    ClassSpec(0, "background", (0, 0, 0)),
    ClassSpec(1, "building", (220, 60, 50)),
    ClassSpec(2, "road", (128, 64, 128)),
    ClassSpec(3, "vegetation", (60, 180, 60)),
    ClassSpec(4, "vehicle", (30, 90, 230)),
)


@dataclass(frozen=True)
class FineClassSpec:
    """One fine semantic class: id (0..254), name, display colour (RGB 0..255)
    and ``coarse``, the name of the class of :data:`DEFAULT_CLASSES` (the paper's five)
    that it refines.  A part's faces carry fine ids (``Part.fine``); every fine id of a
    part maps onto that part's coarse class."""

    id: int
    name: str
    color: tuple[int, int, int]
    coarse: str

    def __post_init__(self):
        require(0 <= self.id <= 254, f"fine classes: id {self.id} out of range; use 0..254 (255 is reserved)")
        require(all(0 <= c <= 255 for c in self.color), f"fine classes.{self.name}: colour values must be 0..255")
        coarse = {c.name for c in DEFAULT_CLASSES}
        require(self.coarse in coarse, f"fine classes.{self.name}: coarse {self.coarse!r} is not one of "
                                       f"{', '.join(sorted(coarse))}")


#: The fine class table: what the neighbourhood's geometry tells apart.  ``none`` is a
#: pixel (or BEV cell) that hits no surface (sky, beyond the far plane); ``kerb`` is the
#: vertical rim (and underside) of a sidewalk slab, ``sidewalk`` its top; ``flat_roof``
#: covers flat roofs, parapets and rooftop units of garages and large buildings;
#: ``crown`` the foliage of deciduous trees and the cones of conifers; ``lawn`` the
#: lawns of lots and parks and the meadows of the outskirts; ``field`` the plane beyond
#: the map; ``bare_ground`` the map's base plane.  Coarse mapping: ``coarse``.
FINE_CLASSES = (
    FineClassSpec(0, "none", (0, 0, 0), "background"),
    FineClassSpec(1, "bare_ground", (128, 118, 92), "background"),
    FineClassSpec(2, "field", (170, 170, 90), "background"),
    FineClassSpec(3, "road", (128, 64, 128), "road"),
    FineClassSpec(4, "sidewalk", (244, 35, 232), "road"),
    FineClassSpec(5, "kerb", (196, 196, 196), "road"),
    FineClassSpec(6, "driveway", (250, 170, 160), "background"),
    FineClassSpec(7, "parking", (250, 170, 30), "background"),
    FineClassSpec(8, "wall", (220, 60, 50), "building"),
    FineClassSpec(9, "roof", (150, 30, 30), "building"),
    FineClassSpec(10, "flat_roof", (255, 120, 90), "building"),
    FineClassSpec(11, "trunk", (120, 80, 40), "vegetation"),
    FineClassSpec(12, "crown", (60, 180, 60), "vegetation"),
    FineClassSpec(13, "hedge", (20, 110, 60), "vegetation"),
    FineClassSpec(14, "lawn", (150, 230, 100), "vegetation"),
    FineClassSpec(15, "car", (30, 90, 230), "vehicle"),
    FineClassSpec(16, "truck", (0, 0, 140), "vehicle"),
)


def fine_class_id(name: str) -> int:
    """Id of the fine class ``name`` in :data:`FINE_CLASSES` (KeyError if unknown)."""
    for c in FINE_CLASSES:
        if c.name == name:
            return c.id
    raise KeyError(name)


@dataclass(frozen=True)
class SunConfig:
    """Directional sun: azimuth (degrees clockwise from north = +y) and elevation.

    The ``sun:`` key of scene files from before conditions existed: it sets the sun of
    the ``clear_noon`` condition (its defaults are clear_noon's); other conditions have
    their own sun (:class:`~swarmgen.config.conditions.ConditionSpec`)."""

    azimuth: float = 135.0
    elevation: float = 50.0
    intensity: float = 0.8
    ambient: float = 0.35

    def __post_init__(self):
        require(0 < self.elevation <= 90, "sun.elevation: must be in (0, 90] degrees")
        require(0 <= self.intensity <= 2 and 0 <= self.ambient <= 1, "sun: intensity in [0,2], ambient in [0,1]")


@dataclass(frozen=True)
class NeighborhoodConfig:
    """Parameters of the ``neighborhood`` generator (lengths in metres)."""

    size: tuple[float, float] = (440.0, 440.0)
    block: tuple[float, float] = (90.0, 60.0)
    road_width: float = 9.0
    sidewalk_width: float = 2.0
    kerb_height: float = 0.15
    lot_width: tuple[float, float] = (16.0, 24.0)
    house_footprint: tuple[float, float] = (8.0, 14.0)
    house_height: tuple[float, float] = (3.0, 7.0)
    large_building_fraction: float = 0.1
    trees_per_lot: tuple[int, int] = (0, 4)
    street_tree_spacing: float = 14.0
    hedge_probability: float = 0.4
    parked_car_probability: float = 0.5
    cars_per_road_km: float = 25.0
    truck_fraction: float = 0.15
    park_fraction: float = 0.12
    #: building variety (docs/terrain.md); the defaults are the paper's suburb.  Roof
    #: styles drawn uniformly per house from ``roof_styles`` (any of ROOF_STYLES); the
    #: default ("gable", "hip") keeps the original draw (60 % gable)
    roof_styles: tuple[str, ...] = ("gable", "hip")
    garage_probability: float = 0.0
    porch_probability: float = 0.0
    #: True: every building draws its own wall, roof and window pattern swatch from the
    #: varied atlas (textures.VARIED) instead of the ten wall and six roof colours
    varied_materials: bool = False
    #: street network (docs/districts.md): "grid" the paper's jittered grid, "organic" a
    #: seeded network grown from it (curved streets, T-junctions, cul-de-sacs)
    streets: str = "grid"

    @property
    def default_variety(self) -> bool:
        """Whether the building-variety fields are all at their defaults."""
        return (tuple(self.roof_styles) == ("gable", "hip") and self.garage_probability == 0
                and self.porch_probability == 0 and not self.varied_materials)

    def __post_init__(self):
        require(min(self.size) >= 50, "neighborhood.size: must be at least 50 m per side")
        require(min(self.block) > 2 * self.lot_width[0] / 2, "neighborhood.block: blocks too small for lots")
        require(self.road_width > 0 and self.sidewalk_width >= 0, "neighborhood: road/sidewalk widths must be positive")
        for name in ("lot_width", "house_footprint", "house_height", "trees_per_lot"):
            lo, hi = getattr(self, name)
            require(0 <= lo <= hi, f"neighborhood.{name}: need 0 <= low <= high, got {lo}, {hi}")
        for name in ("large_building_fraction", "hedge_probability", "parked_car_probability",
                     "truck_fraction", "park_fraction"):
            v = getattr(self, name)
            require(0 <= v <= 1, f"neighborhood.{name}: must be in [0, 1], got {v}")
        object.__setattr__(self, "roof_styles", tuple(self.roof_styles))
        require(len(self.roof_styles) > 0, f"neighborhood.roof_styles: give at least one of {', '.join(ROOF_STYLES)}")
        for r in self.roof_styles:
            require(r in ROOF_STYLES, f"neighborhood.roof_styles: unknown roof {r!r}; valid: {', '.join(ROOF_STYLES)}")
        for name in ("garage_probability", "porch_probability"):
            v = getattr(self, name)
            require(0 <= v <= 1, f"neighborhood.{name}: must be in [0, 1], got {v}")
        require(self.streets in STREETS,
                f"neighborhood.streets: unknown street network {self.streets!r}; valid: {', '.join(STREETS)}")


#: street networks of the neighbourhood (NeighborhoodConfig.streets)
STREETS = ("grid", "organic")

#: roof styles of the neighbourhood's houses (NeighborhoodConfig.roof_styles)
ROOF_STYLES = ("gable", "hip", "flat", "shed", "mansard")

#: generators that lay their map on the ``terrain:`` field (the others are flat)
TERRAIN_GENERATORS = ("neighborhood", "downtown", "rural", "mixed")


@dataclass(frozen=True)
class TerrainConfig:
    """The ``terrain:`` block: a seeded smooth height field under the map
    (scene/terrain.py, docs/terrain.md).  ``relief``: range of the ground height over
    the map, metres (0 = the flat map of the paper); ``scale``: radius of the hills,
    metres; ``cell``: spacing of the ground mesh's vertices, metres."""

    relief: float = 0.0
    scale: float = 120.0
    cell: float = 4.0

    def __post_init__(self):
        require(0 <= self.relief <= 200, f"terrain.relief: must be in [0, 200] m, got {self.relief}")
        require(20 <= self.scale <= 5000, f"terrain.scale: must be in [20, 5000] m, got {self.scale}")
        require(1 <= self.cell <= 10, f"terrain.cell: must be in [1, 10] m, got {self.cell}")


@dataclass(frozen=True)
class DowntownConfig:
    """Parameters of the ``downtown`` generator (lengths in metres, docs/districts.md).

    A grid of wide streets (``lanes_per_direction`` driving lanes of ``lane_width``
    each way, so the carriageway is ``2 * lanes_per_direction * lane_width`` wide)
    around raised blocks with a sidewalk rim; each block is a plaza or holds several
    buildings (boxes, L shapes and stepped towers of ``building_height``) with flat
    roofs and rooftop units, and ground-level parking lots.
    """

    size: tuple[float, float] = (440.0, 440.0)
    block: tuple[float, float] = (80.0, 64.0)
    lane_width: float = 3.5
    lanes_per_direction: int = 2
    sidewalk_width: float = 4.0
    kerb_height: float = 0.15
    building_width: tuple[float, float] = (14.0, 30.0)
    building_height: tuple[float, float] = (12.0, 90.0)
    stepped_fraction: float = 0.3
    l_shape_fraction: float = 0.25
    plaza_fraction: float = 0.15
    parking_lot_fraction: float = 0.1
    street_tree_spacing: float = 12.0
    cars_per_lane_km: float = 45.0
    truck_fraction: float = 0.1

    def __post_init__(self):
        require(min(self.size) >= 150, "downtown.size: must be at least 150 m per side (two streets each way)")
        require(min(self.block) >= 30, "downtown.block: blocks must be at least 30 m per side")
        require(2.8 <= self.lane_width <= 5.0, f"downtown.lane_width: must be in [2.8, 5] m, got {self.lane_width}")
        require(1 <= self.lanes_per_direction <= 3,
                f"downtown.lanes_per_direction: must be 1, 2 or 3, got {self.lanes_per_direction}")
        require(0 <= self.sidewalk_width <= 8, "downtown.sidewalk_width: must be in [0, 8] m")
        require(0 <= self.kerb_height <= 0.3, "downtown.kerb_height: must be in [0, 0.3] m")
        for name in ("building_width", "building_height"):
            lo, hi = getattr(self, name)
            require(4 <= lo <= hi, f"downtown.{name}: need 4 <= low <= high, got {lo}, {hi}")
        require(self.building_width[1] <= min(self.block) - 2 * self.sidewalk_width,
                "downtown.building_width: the high end must fit in a block (block - 2 sidewalk_width)")
        require(self.building_height[1] <= 300, "downtown.building_height: at most 300 m")
        for name in ("stepped_fraction", "l_shape_fraction", "plaza_fraction", "parking_lot_fraction",
                     "truck_fraction"):
            v = getattr(self, name)
            require(0 <= v <= 1, f"downtown.{name}: must be in [0, 1], got {v}")
        require(self.stepped_fraction + self.l_shape_fraction <= 1,
                "downtown: stepped_fraction + l_shape_fraction must be at most 1")
        require(self.plaza_fraction + self.parking_lot_fraction <= 1,
                "downtown: plaza_fraction + parking_lot_fraction must be at most 1")
        require(self.street_tree_spacing >= 4, "downtown.street_tree_spacing: must be at least 4 m")
        require(0 <= self.cars_per_lane_km <= 150, "downtown.cars_per_lane_km: must be in [0, 150]")

    @property
    def road_width(self) -> float:
        """Carriageway width, metres."""
        return 2 * self.lanes_per_direction * self.lane_width


@dataclass(frozen=True)
class RuralConfig:
    """Parameters of the ``rural`` generator (lengths in metres, docs/districts.md).

    A loop road with rounded corners and bends, joined by a straight cross road at two
    T-junctions; the land between is cut into fields of crops (rows of varied spacing,
    direction and colour), with farmsteads (house, barns, sheds, yard), tree lines
    along field edges and woods.
    """

    size: tuple[float, float] = (480.0, 480.0)
    road_width: float = 7.0
    loop_inset: float = 60.0
    corner_radius: tuple[float, float] = (35.0, 70.0)
    bend_radius: tuple[float, float] = (60.0, 120.0)
    field_size: tuple[float, float] = (40.0, 110.0)
    farmsteads: tuple[int, int] = (3, 5)
    woods: tuple[int, int] = (2, 4)
    wood_radius: tuple[float, float] = (20.0, 45.0)
    tree_line_probability: float = 0.35
    cars_per_road_km: float = 10.0
    truck_fraction: float = 0.3

    def __post_init__(self):
        require(min(self.size) >= 250, "rural.size: must be at least 250 m per side")
        require(5.0 <= self.road_width <= 10.0, f"rural.road_width: must be in [5, 10] m, got {self.road_width}")
        require(20 <= self.loop_inset <= min(self.size) / 4,
                "rural.loop_inset: the loop road's distance from the map edge must be in [20, size/4] m")
        for name in ("corner_radius", "bend_radius", "field_size", "wood_radius"):
            lo, hi = getattr(self, name)
            require(0 < lo <= hi, f"rural.{name}: need 0 < low <= high, got {lo}, {hi}")
        require(self.corner_radius[0] >= 2 * self.road_width,
                "rural.corner_radius: must be at least twice road_width (lanes stay on the road)")
        require(self.bend_radius[0] >= 2 * self.road_width,
                "rural.bend_radius: must be at least twice road_width (lanes stay on the road)")
        require(self.field_size[0] >= 15, "rural.field_size: fields must be at least 15 m")
        for name in ("farmsteads", "woods"):
            lo, hi = getattr(self, name)
            require(0 <= lo <= hi <= 20, f"rural.{name}: need 0 <= low <= high <= 20, got {lo}, {hi}")
        for name in ("tree_line_probability", "truck_fraction"):
            v = getattr(self, name)
            require(0 <= v <= 1, f"rural.{name}: must be in [0, 1], got {v}")
        require(0 <= self.cars_per_road_km <= 100, "rural.cars_per_road_km: must be in [0, 100]")


@dataclass(frozen=True)
class SceneConfig:
    """A scene spec: which generator, its seed (null = the dataset seed), parameters,
    the class table and lighting."""

    generator: str = "neighborhood"
    seed: int | None = None
    neighborhood: NeighborhoodConfig = field(default_factory=NeighborhoodConfig)
    #: parameters of the ``downtown`` and ``rural`` generators (docs/districts.md)
    downtown: DowntownConfig = field(default_factory=DowntownConfig)
    rural: RuralConfig = field(default_factory=RuralConfig)
    #: ground relief under the map (docs/terrain.md); default flat
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    classes: tuple[ClassSpec, ...] = DEFAULT_CLASSES
    sun: SunConfig = field(default_factory=SunConfig)
    ground_texture_resolution: float = 0.25
    # conditions (docs/conditions.md): the table is the built-in one with ``conditions``
    # entries added or replacing by name; ``condition`` picks one; the overrides below
    # (null = the condition's own) change the picked one, e.g. for campaign sweeps
    condition: str = "clear_noon"
    conditions: tuple[ConditionSpec, ...] = ()
    visibility: float | str | None = None
    sun_azimuth: float | None = None
    sun_elevation: float | None = None
    #: road traffic (a :class:`TrafficConfig`); YAML ``traffic: moving`` is short for
    #: ``traffic: {mode: moving}``.  Typed Any so that __post_init__, not the generic
    #: union check, reports a bad value (the message names the bad key).
    traffic: Any = field(default_factory=TrafficConfig)

    def __post_init__(self):
        object.__setattr__(self, "traffic", _traffic_config(self.traffic))
        require(self.seed is None or 0 <= self.seed < 2**63, f"seed: must be null or an integer >= 0, got {self.seed}")
        require(self.generator.isidentifier(), f"generator: {self.generator!r} is not a generator name")
        require(self.terrain.relief == 0 or self.generator in TERRAIN_GENERATORS,
                f"terrain.relief: the {self.generator!r} generator is flat; set relief 0 or use "
                f"{', '.join(TERRAIN_GENERATORS)}")
        ids = [c.id for c in self.classes]
        names = [c.name for c in self.classes]
        require(len(set(ids)) == len(ids), "classes: ids must be unique")
        require(len(set(names)) == len(names), "classes: names must be unique")
        need = {"background", "building", "road", "vegetation", "vehicle"}
        missing = sorted(need - set(names))
        if missing:
            require(False, f"classes: missing class {missing[0]!r}; the generator needs {sorted(need)}")
        require(0.05 <= self.ground_texture_resolution <= 2.0,
                "ground_texture_resolution: metres per texel must be in [0.05, 2]")
        if isinstance(self.visibility, float) and self.visibility == float("inf"):
            object.__setattr__(self, "visibility", "inf")  # configs stay valid JSON
        self.condition_spec()  # validates the table, the name and the overrides

    def condition_table(self) -> dict[str, ConditionSpec]:
        """Name -> :class:`ConditionSpec` of this scene (built-in table, ``sun`` applied to
        clear_noon, then the ``conditions`` entries)."""
        from dataclasses import replace

        defaults = list(DEFAULT_CONDITIONS)
        if self.sun != SunConfig():
            require(all(c.name != "clear_noon" for c in self.conditions),
                    "sun: clear_noon is also given under conditions; set its sun in one place")
            s = self.sun
            defaults[0] = replace(defaults[0], sun_azimuth=s.azimuth % 360.0, sun_elevation=s.elevation,
                                  sun_intensity=s.intensity, ambient=s.ambient)
        return condition_table(defaults, self.conditions)

    def without_condition(self) -> "SceneConfig":
        """This spec with the light (``sun`` and every condition field) at the defaults: the
        same geometry and albedo, lit by clear_noon (``scene.lighting.relight`` re-lights it)."""
        from dataclasses import replace

        return replace(self, sun=SunConfig(), condition="clear_noon", conditions=(), visibility=None,
                       sun_azimuth=None, sun_elevation=None)

    def condition_spec(self) -> ConditionSpec:
        """The condition this scene is rendered under, with the overrides applied."""
        from dataclasses import replace

        table = self.condition_table()
        require(self.condition in table, f"condition: unknown {self.condition!r}; valid: {', '.join(table)}")
        spec = table[self.condition]
        over = {}
        if self.visibility is not None:
            require(visibility_ok(self.visibility),
                    f"visibility: must be metres > 0 or inf, got {self.visibility!r}")
            over["visibility"] = self.visibility
        if self.sun_azimuth is not None:
            over["sun_azimuth"] = self.sun_azimuth % 360.0
        if self.sun_elevation is not None:
            require(0 < self.sun_elevation <= 90,
                    f"sun_elevation: must be in (0, 90] degrees, got {self.sun_elevation}")
            over["sun_elevation"] = self.sun_elevation
        return replace(spec, **over) if over else spec

    def class_id(self, name: str) -> int:
        for c in self.classes:
            if c.name == name:
                return c.id
        raise KeyError(name)


def _traffic_config(value) -> TrafficConfig:
    """``SceneConfig.traffic`` from a TrafficConfig, a mode name or a mapping."""
    if isinstance(value, TrafficConfig):
        return value
    if isinstance(value, str):
        return TrafficConfig(mode=value)
    if isinstance(value, dict):
        return from_dict(TrafficConfig, value, "traffic")
    raise ConfigError(f"traffic: expected one of {', '.join(TRAFFIC_MODES)} or a mapping "
                      f"(mode, speed_range, time_step), got {value!r}")
