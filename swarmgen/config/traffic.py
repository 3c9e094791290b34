"""Traffic configuration: whether the in-lane vehicles of a scene drive, and how fast."""

from __future__ import annotations

from dataclasses import dataclass

from .base import require

TRAFFIC_MODES = ("moving", "parked", "none")
#: vehicle kinds: ``Traffic.kind`` and a shard's vehicle table index into this tuple
VEHICLE_KINDS = ("car", "truck")


@dataclass(frozen=True)
class TrafficConfig:
    """The scene's road traffic.

    mode        : ``parked`` (default: the in-lane ``traffic_*`` vehicles stand still, the
                  scene is static, a pure function of the seed), ``moving`` (they
                  drive along the road graph; parked cars in driveways and lots stay) or
                  ``none`` (no in-lane vehicles; parked cars stay).
    speed_range : (low, high) desired speed of each driving vehicle, m/s, drawn
                  uniformly per vehicle.
    time_step   : step of the traffic simulation, seconds (poses between steps are
                  interpolated).
    """

    mode: str = "parked"
    speed_range: tuple[float, float] = (8.0, 14.0)
    time_step: float = 0.1

    def __post_init__(self):
        require(self.mode in TRAFFIC_MODES,
                f"traffic: {self.mode!r} is not a traffic mode; use one of {', '.join(TRAFFIC_MODES)}")
        lo, hi = self.speed_range
        require(0 < lo <= hi <= 40,
                f"traffic.speed_range: need 0 < low <= high <= 40 m/s, got {lo}, {hi}")
        require(0.01 <= self.time_step <= 0.5,
                f"traffic.time_step: must be in [0.01, 0.5] seconds, got {self.time_step}")
