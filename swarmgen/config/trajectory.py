"""Flight configuration: centre path, formation, attitude, jitter and camera."""

from __future__ import annotations

from dataclasses import dataclass, field

from .base import require


@dataclass(frozen=True)
class PathConfig:
    """Formation-centre path: a Lissajous curve with altitude oscillation.

    x(t) = amplitude[0] * sin(2*pi*freq[0]*t/period + phase[0])
    y(t) = amplitude[1] * sin(2*pi*freq[1]*t/period + phase[1])
    z(t) = altitude + altitude_amplitude * sin(2*pi*t/altitude_period)
    Angles in radians, lengths in metres, times in seconds.  The default 1:2 ratio
    gives the paper's figure-8; ``period`` is the time of one full figure-8.
    """

    kind: str = "lissajous"
    amplitude: tuple[float, float] = (100.0, 100.0)
    freq: tuple[int, int] = (1, 2)
    phase: tuple[float, float] = (0.0, 0.0)
    period: float = 30.0
    altitude: float = 50.0
    altitude_amplitude: float = 10.0
    altitude_period: float = 30.0

    def __post_init__(self):
        require(self.kind == "lissajous", f"path.kind: unknown path {self.kind!r}; valid: lissajous")
        require(all(f > 0 for f in self.freq), "path.freq: frequencies must be positive integers")
        require(self.period > 0, "path.period: must be > 0 seconds")
        require(self.altitude_period > 0, "path.altitude_period: must be > 0 seconds")
        require(self.altitude - abs(self.altitude_amplitude) > 1.0,
                "path.altitude: the lowest altitude (altitude - |altitude_amplitude|) must be above 1 m")


@dataclass(frozen=True)
class FormationConfig:
    """A rows x cols grid around the centre that rotates as it flies.

    ``rows`` / ``cols`` of 0 mean "near-square grid for the drone count".
    Spacing is (along the grid's x axis, along its y axis) in metres; the grid turns
    about the vertical axis through the centre at ``rotation_rate`` degrees/second
    starting from ``rotation_offset`` degrees.
    """

    rows: int = 0
    cols: int = 0
    spacing: tuple[float, float] = (8.0, 16.0)
    rotation_rate: float = 12.0
    rotation_offset: float = 0.0

    def __post_init__(self):
        require(self.rows >= 0 and self.cols >= 0, "formation.rows/cols: must be >= 0 (0 = automatic)")
        require(all(s > 0 for s in self.spacing), "formation.spacing: must be > 0 metres")


@dataclass(frozen=True)
class AttitudeConfig:
    """Camera attitude: yaw follows the path tangent, pitch oscillates, roll by column.

    Pitch (degrees, negative = below the horizon) sweeps pitch_range over pitch_period
    seconds: pitch(t) = mid + half * sin(2*pi*t/pitch_period).
    Base roll is +roll_by_column for the right half of the grid, - for the left half.
    """

    pitch_range: tuple[float, float] = (-70.0, -45.0)
    pitch_period: float = 30.0
    roll_by_column: float = 10.0
    yaw_offset: float = 0.0

    def __post_init__(self):
        lo, hi = self.pitch_range
        require(-90.0 <= lo <= hi <= 90.0, "attitude.pitch_range: need -90 <= low <= high <= 90 degrees")
        require(self.pitch_period > 0, "attitude.pitch_period: must be > 0 seconds")


@dataclass(frozen=True)
class JitterConfig:
    """Per-drone smooth random perturbation, bounded by the amplitudes.

    Each drone and axis draws ``components`` sinusoids with random phase and a
    frequency in (0, max_frequency] Hz from the dataset seed; the sum is scaled so
    |jitter| <= amplitude always.  Degrees for angles, metres for position.
    """

    yaw: float = 10.0
    pitch: float = 5.0
    roll: float = 5.0
    position: tuple[float, float, float] = (1.0, 1.0, 1.0)
    max_frequency: float = 0.2
    components: int = 3

    def __post_init__(self):
        require(min(self.yaw, self.pitch, self.roll) >= 0, "jitter: amplitudes must be >= 0")
        require(min(self.position) >= 0, "jitter.position: amplitudes must be >= 0")
        require(self.max_frequency > 0, "jitter.max_frequency: must be > 0 Hz")
        require(self.components >= 1, "jitter.components: must be >= 1")


@dataclass(frozen=True)
class CameraConfig:
    """Pinhole camera.  ``fov`` is the horizontal field of view in degrees."""

    width: int = 224
    height: int = 224
    fov: float = 90.0
    near: float = 0.5
    far: float = 1000.0

    def __post_init__(self):
        require(self.width > 0 and self.height > 0,
                f"camera: resolution must be positive, got {self.width}x{self.height}")
        require(self.width <= 8192 and self.height <= 8192,
                f"camera: resolution {self.width}x{self.height} is too large; use at most 8192 per side")
        require(0 < self.fov < 179, f"camera.fov: must be in (0, 179) degrees, got {self.fov}")
        require(0 < self.near < self.far, "camera: need 0 < near < far (metres)")


@dataclass(frozen=True)
class TrajectoryConfig:
    """Everything that decides where each drone's camera is at each frame.

    The flight lasts ``duration`` seconds (default: one full figure-8); frame k of
    n is at t = k * duration / n.
    """

    drones: int = 16
    frames: int = 1400
    duration: float = 30.0
    path: PathConfig = field(default_factory=PathConfig)
    formation: FormationConfig = field(default_factory=FormationConfig)
    attitude: AttitudeConfig = field(default_factory=AttitudeConfig)
    jitter: JitterConfig = field(default_factory=JitterConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)

    def __post_init__(self):
        require(self.drones >= 1, f"drones: must be >= 1, got {self.drones}")
        require(self.frames >= 1, f"frames: must be >= 1, got {self.frames}")
        require(self.duration > 0, "duration: must be > 0 seconds")
        f = self.formation
        if f.rows and f.cols:
            require(f.rows * f.cols >= self.drones,
                    f"formation: {f.rows}x{f.cols} grid holds fewer than {self.drones} drones; "
                    "enlarge it or set rows/cols to 0")
