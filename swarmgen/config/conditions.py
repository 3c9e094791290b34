"""Conditions: time of day, sky and atmosphere, as a named table in the scene spec.

A :class:`ConditionSpec` sets everything about the light and the air that does not
change the geometry: the sun (direction, colour, intensity, whether it casts hard
shadows), the ambient (sky) light, the sky's colour gradient and the atmosphere
(meteorological visibility and airlight colour).  Colours are linear RGB in [0, 1]
in the renderer's output units (MuJoCo writes its lit colours without a gamma step,
so "linear" here means: the values the renderer writes, divided by 255).

The atmosphere is homogeneous extinction (Koschmieder's law), applied per pixel to the
renderer's output (see :mod:`swarmgen.render.atmosphere` and docs/conditions.md):

    rgb / 255 = lit / 255 * t + airlight * (1 - t),   t = exp(-beta * range),
    beta = 3.912 / visibility  (1/m; visibility "inf" -> beta = 0, no atmosphere)

``visibility`` is metres or the string ``"inf"`` (clear air); a float infinity given in
Python is stored as ``"inf"`` so configs stay valid JSON.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .base import require

#: Koschmieder's constant: -ln(0.02), the 2 % contrast threshold that defines visibility
KOSCHMIEDER = 3.912

RGB = tuple[float, float, float]


def _rgb_ok(c) -> bool:
    return all(0.0 <= float(v) <= 1.0 for v in c)


@dataclass(frozen=True)
class ConditionSpec:
    """One named condition (angles in degrees, colours linear RGB in [0, 1]).

    sun_azimuth   : degrees clockwise from north (+y), [0, 360)
    sun_elevation : degrees above the horizon, (0, 90]
    sun_color, sun_intensity : the sun's diffuse light is ``sun_intensity * sun_color``
    sun_shadows   : the sun casts hard shadows (baked / shadow map); false for a light
                    that stands for the diffuse overcast sky
    ambient, ambient_color   : ambient (sky) light ``ambient * ambient_color``
    sky_top, sky_bottom      : the sky gradient's two ends (MuJoCo skybox ``rgb1``/``rgb2``;
                               the pyrender backend clears to their mean, the horizon colour)
    visibility    : metres (> 0) or ``"inf"`` (no atmosphere)
    airlight      : colour of the air light scattered towards the camera (what the
                    atmosphere fades to; sky pixels take it when visibility is finite)
    """

    name: str
    sun_azimuth: float = 135.0
    sun_elevation: float = 50.0
    sun_color: RGB = (1.0, 1.0, 1.0)
    sun_intensity: float = 0.8
    sun_shadows: bool = True
    ambient: float = 0.35
    ambient_color: RGB = (1.0, 1.0, 1.0)
    sky_top: RGB = (0.55, 0.7, 0.9)
    sky_bottom: RGB = (0.85, 0.9, 0.95)
    visibility: float | str = "inf"
    airlight: RGB = (0.7, 0.8, 0.92)

    def __post_init__(self):
        n = self.name
        require(isinstance(n, str) and n.isidentifier(),
                f"conditions: name {n!r} must be a word of letters, digits and _ (e.g. clear_noon)")
        if isinstance(self.visibility, float) and math.isinf(self.visibility) and self.visibility > 0:
            object.__setattr__(self, "visibility", "inf")
        require(0.0 <= self.sun_azimuth < 360.0, f"conditions.{n}.sun_azimuth: must be in [0, 360) degrees, "
                f"got {self.sun_azimuth}")
        require(0.0 < self.sun_elevation <= 90.0, f"conditions.{n}.sun_elevation: must be in (0, 90] degrees, "
                f"got {self.sun_elevation}")
        require(0.0 <= self.sun_intensity <= 2.0, f"conditions.{n}.sun_intensity: must be in [0, 2], "
                f"got {self.sun_intensity}")
        require(0.0 <= self.ambient <= 1.0, f"conditions.{n}.ambient: must be in [0, 1], got {self.ambient}")
        for key in ("sun_color", "ambient_color", "sky_top", "sky_bottom", "airlight"):
            require(_rgb_ok(getattr(self, key)),
                    f"conditions.{n}.{key}: RGB values must be in [0, 1], got {list(getattr(self, key))}")
        v = self.visibility
        require(visibility_ok(v), f"conditions.{n}.visibility: must be metres > 0 or inf, got {v!r}")

    @property
    def beta(self) -> float:
        """Extinction coefficient (1/m): 3.912 / visibility, 0.0 for clear air."""
        return extinction(self.visibility)

    @property
    def sky_horizon(self) -> RGB:
        """The gradient's middle (the colour at the horizon): the pyrender backend's sky."""
        return tuple((a + b) / 2 for a, b in zip(self.sky_top, self.sky_bottom))

    def attrs(self) -> dict:
        """What a shard stores about the condition (JSON-ready), enough to invert the
        atmosphere with the stored depth and intrinsics (docs/format.md)."""
        return {
            "name": self.name,
            "sun": {"azimuth": self.sun_azimuth, "elevation": self.sun_elevation,
                    "color": list(self.sun_color), "intensity": self.sun_intensity,
                    "shadows": self.sun_shadows},
            "ambient": {"intensity": self.ambient, "color": list(self.ambient_color)},
            "sky": {"top": list(self.sky_top), "bottom": list(self.sky_bottom)},
            "visibility": self.visibility,
            "beta": self.beta,
            "airlight": list(self.airlight),
            "relation": "rgb/255 = lit/255 * t + airlight * (1 - t), t = exp(-beta * range), "
                        "range = depth * |K^-1 [u, v, 1]| (t = 0 where depth = 0); rounded to nearest",
        }


def visibility_ok(v) -> bool:
    """True for metres > 0 (finite) or ``"inf"``."""
    if isinstance(v, str):
        return v == "inf"
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0


def extinction(visibility: float | str) -> float:
    """beta (1/m) of a visibility: 3.912 / visibility; 0.0 for ``"inf"``."""
    return 0.0 if visibility == "inf" else KOSCHMIEDER / float(visibility)


#: The built-in table.  clear_noon is today's (pre-conditions) light: the SunConfig
#: defaults and the sky gradient the renderers always had, no atmosphere.
DEFAULT_CONDITIONS: tuple[ConditionSpec, ...] = (
    ConditionSpec("clear_noon"),
    ConditionSpec("clear_morning", sun_azimuth=100.0, sun_elevation=20.0, sun_color=(1.0, 0.86, 0.72),
                  sun_intensity=0.75, ambient=0.3, ambient_color=(0.88, 0.94, 1.0),
                  sky_top=(0.45, 0.62, 0.86), sky_bottom=(0.93, 0.86, 0.78), airlight=(0.86, 0.84, 0.82)),
    ConditionSpec("clear_sunset", sun_azimuth=290.0, sun_elevation=7.0, sun_color=(1.0, 0.62, 0.36),
                  sun_intensity=0.9, ambient=0.32, ambient_color=(0.80, 0.76, 0.92),
                  sky_top=(0.30, 0.38, 0.62), sky_bottom=(0.98, 0.62, 0.40), airlight=(0.92, 0.68, 0.52)),
    ConditionSpec("overcast", sun_azimuth=135.0, sun_elevation=90.0, sun_intensity=0.4, sun_shadows=False,
                  ambient=0.5, ambient_color=(0.96, 0.98, 1.0),
                  sky_top=(0.70, 0.72, 0.75), sky_bottom=(0.82, 0.83, 0.85), visibility=8000.0,
                  airlight=(0.78, 0.79, 0.81)),
    ConditionSpec("hazy", sun_azimuth=135.0, sun_elevation=40.0, sun_color=(1.0, 0.95, 0.86),
                  sun_intensity=0.6, ambient=0.42, ambient_color=(0.95, 0.96, 0.97),
                  sky_top=(0.70, 0.75, 0.80), sky_bottom=(0.88, 0.88, 0.86), visibility=1500.0,
                  airlight=(0.84, 0.84, 0.82)),
    ConditionSpec("foggy", sun_azimuth=135.0, sun_elevation=35.0, sun_intensity=0.15, sun_shadows=False,
                  ambient=0.62, sky_top=(0.80, 0.81, 0.82), sky_bottom=(0.84, 0.85, 0.86), visibility=250.0,
                  airlight=(0.82, 0.83, 0.84)),
)


def condition_table(defaults, extra) -> dict[str, ConditionSpec]:
    """Name -> spec: ``defaults`` with the entries of ``extra`` added or replacing by name."""
    table = {c.name: c for c in defaults}
    names = [c.name for c in extra]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        require(False, f"conditions: {dup[0]!r} is given twice; give each condition once")
    table.update({c.name: c for c in extra})
    return table
