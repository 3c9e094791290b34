"""Flight configuration: centre path, formation, attitude, jitter and camera."""

from __future__ import annotations

from dataclasses import dataclass, field

from .base import require

#: what the path's altitude is measured from (PathConfig.altitude_reference)
ALTITUDE_REFERENCES = ("datum", "terrain")


@dataclass(frozen=True)
class PathConfig:
    """Formation-centre path: a Lissajous curve with altitude oscillation.

    x(t) = amplitude[0] * sin(2*pi*freq[0]*t/period + phase[0])
    y(t) = amplitude[1] * sin(2*pi*freq[1]*t/period + phase[1])
    z(t) = altitude + altitude_amplitude * sin(2*pi*t/altitude_period)
    Angles in radians, lengths in metres, times in seconds.  The default 1:2 ratio
    gives the paper's figure-8; ``period`` is the time of one full figure-8.

    ``altitude_reference``: ``datum`` (default, the paper's: z is above z = 0 whatever
    the ground) or ``terrain``: every drone's z is above the scene's ground under it,
    z_d = h(x_d, y_d) + z (docs/terrain.md; the planner then needs the scene's height
    field, ``plan_flight(..., ground=terrain)``).
    """

    kind: str = "lissajous"
    amplitude: tuple[float, float] = (100.0, 100.0)
    freq: tuple[int, int] = (1, 2)
    phase: tuple[float, float] = (0.0, 0.0)
    period: float = 30.0
    altitude: float = 50.0
    altitude_amplitude: float = 10.0
    altitude_period: float = 30.0
    altitude_reference: str = "datum"

    def __post_init__(self):
        require(self.altitude_reference in ALTITUDE_REFERENCES,
                f"path.altitude_reference: unknown {self.altitude_reference!r}; valid: {', '.join(ALTITUDE_REFERENCES)}")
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


DYNAMICS = ("kinematic", "quadrotor")
TURBULENCE = {"none": 0.0, "light": 15.0, "moderate": 30.0, "severe": 45.0}  # W20, knots (MIL-F-8785C)
CAMERA_MOUNTS = ("gimbal", "fixed")
WIND_SHEAR = ("none", "log", "power")
SWARM_MODES = ("grid", "independent", "leader_follower")


@dataclass(frozen=True)
class WindConfig:
    """Mean wind plus Dryden turbulence (MIL-F-8785C, low altitude), world frame.

    ``mean`` (m/s, world x east, y north, z up) is the velocity of the air mass.
    ``turbulence`` names the MIL-F-8785C low-altitude intensity, given there as the
    wind speed at 20 ft, W20: light 15 kt, moderate 30 kt, severe 45 kt ("none": calm).
    With h the mean flight altitude in feet (clamped to 10..1000 ft):
    sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4,
    L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2 (lengths converted to metres).
    The turbulence is a frozen field advected by the mean wind (Taylor's hypothesis),
    so it needs a mean wind of at least 0.5 m/s; see :mod:`swarmgen.flight.wind`.

    Discrete gusts (``gusts`` > 0, default 0 = none): that many MIL-F-8785C "1-cosine"
    gusts, each v(s) = v_m / 2 (1 - cos(pi s / d_m)) for 0 <= s <= 2 d_m (the spec's
    rise over d_m and its mirror image back to 0), s the distance the gust front has
    travelled past the point; ``gust_amplitude`` v_m (m/s) and ``gust_length`` d_m (m)
    for the (u along the wind, v across it, w up) components; defaults (3.5, 3.5, 3.0)
    m/s over (120, 120, 80) m are those of MATLAB Aerospace Blockset's Discrete Wind
    Gust Model.  The fronts cross the origin at seeded times uniform over the flight,
    frozen in the air like the turbulence (needs a mean wind of at least 0.5 m/s).

    ``shear`` (default ``none``: the mean wind is the same at every height): ``log``,
    MIL-F-8785C's low-altitude profile U(z) = U ln(z / z0) / ln(z_ref / z0) with
    ``roughness`` z0 = 0.04572 m (0.15 ft, the spec's Category C figure) and
    ``shear_height`` z_ref = 6.096 m (20 ft); or ``power``, U(z) = U (z / z_ref)^alpha,
    ``shear_exponent`` alpha = 0.143 (1/7, neutral air over open country).  ``mean``'s
    horizontal part is then the wind at z_ref; z is the height above the datum.
    """

    mean: tuple[float, float, float] = (0.0, 0.0, 0.0)
    turbulence: str = "none"
    gusts: int = 0
    gust_amplitude: tuple[float, float, float] = (3.5, 3.5, 3.0)
    gust_length: tuple[float, float, float] = (120.0, 120.0, 80.0)
    shear: str = "none"
    shear_height: float = 6.096
    shear_exponent: float = 0.143
    roughness: float = 0.04572

    def __post_init__(self):
        require(self.turbulence in TURBULENCE,
                f"wind.turbulence: unknown intensity {self.turbulence!r}; valid: {', '.join(TURBULENCE)}")
        speed = sum(v * v for v in self.mean) ** 0.5
        require(self.turbulence == "none" or speed >= 0.5,
                "wind.turbulence: a frozen turbulence field is advected by the mean wind; "
                "set wind.mean to at least 0.5 m/s or turbulence to none")
        require(self.gusts >= 0, "wind.gusts: the number of discrete gusts must be >= 0")
        require(self.gusts == 0 or speed >= 0.5,
                "wind.gusts: discrete gusts are frozen in the air and advected by the mean wind; "
                "set wind.mean to at least 0.5 m/s or gusts to 0")
        require(min(self.gust_length) > 0, "wind.gust_length: must be > 0 metres (u, v, w)")
        require(self.shear in WIND_SHEAR, f"wind.shear: unknown profile {self.shear!r}; valid: {', '.join(WIND_SHEAR)}")
        require(self.roughness > 0 and self.shear_height > self.roughness,
                "wind: need 0 < roughness < shear_height (metres)")
        require(0 <= self.shear_exponent <= 1, "wind.shear_exponent: must be in [0, 1]")


@dataclass(frozen=True)
class SensorConfig:
    """IMU and GNSS-like position noise (consumer-grade defaults).

    IMU (gyro rad/s, accelerometer m/s^2, body axes) sampled every ``imu_every``
    physics steps; white noise of density ``*_noise`` (per sqrt(Hz)) plus a bias
    doing a random walk of density ``*_bias_walk`` (per s per sqrt(Hz)).
    Defaults: noise densities of the InvenSense MPU-9250 datasheet (gyro
    0.01 deg/s/sqrt(Hz) = 1.75e-4 rad/s/sqrt(Hz); accelerometer 300 ug/sqrt(Hz) =
    2.94e-3 m/s^2/sqrt(Hz)); bias random walks of the order used for such parts in
    visual-inertial tool chains (Kalibr's IMU noise model; gyro 2e-5 rad/s^2/sqrt(Hz),
    accelerometer 3e-3 m/s^3/sqrt(Hz)).  GNSS: position at ``gnss_rate`` Hz with white
    Gaussian error of standard deviation ``gnss_sigma`` (m; east, north, up): a
    u-blox M8-class receiver's 2.5 m CEP horizontal is sigma = 2.5 / 1.1774 = 2.1 m.
    """

    imu_every: int = 1
    gyro_noise: float = 1.75e-4
    gyro_bias_walk: float = 2.0e-5
    accel_noise: float = 2.94e-3
    accel_bias_walk: float = 3.0e-3
    gnss_rate: float = 10.0
    gnss_sigma: tuple[float, float, float] = (2.1, 2.1, 3.5)

    def __post_init__(self):
        require(self.imu_every >= 1, "sensors.imu_every: must be >= 1 physics step")
        require(min(self.gyro_noise, self.gyro_bias_walk, self.accel_noise, self.accel_bias_walk) >= 0,
                "sensors: noise densities must be >= 0")
        require(0 < self.gnss_rate <= 50, "sensors.gnss_rate: must be in (0, 50] Hz")
        require(min(self.gnss_sigma) >= 0, "sensors.gnss_sigma: must be >= 0 metres")


@dataclass(frozen=True)
class QuadrotorConfig:
    """Physical flight of an X2-class quadrotor (``trajectory.dynamics: quadrotor``).

    BODY axes x forward, y left, z up (thrust along +z), origin at the centre of mass.
    Sources of the defaults:

    * ``mass`` 1.325 kg, ``thrust_max`` 13 N per rotor, ``yaw_coefficient`` 0.0201 m
      (reaction torque / thrust), rotor positions (+-0.14, +-0.18) m (arm length
      0.228 m): MuJoCo Menagerie ``skydio_x2/x2.xml`` (four rotor geoms of 0.25 kg and a
      0.325 kg core; motor ctrlrange 0..13 N; actuator gear 0 0 1 0 0 +-0.0201; hover
      keyframe 3.2496 N per rotor = m g / 4).  Thrust-to-weight 52 / 13.0 = 4.0.
    * ``inertia`` (0.0366, 0.0254, 0.0605) kg m^2: the diagonal of the inertia tensor
      MuJoCo computes from those same geoms (ellipsoids .13 x .13 x .01 m at the rotor
      sites, .16 x .04 x .02 m core) about their centre of mass (off-diagonal Ixz =
      -0.0021 neglected).
    * ``motor_time_constant`` 0.005 s: RotorPy's Hummingbird ``tau_m`` (first-order
      motor response; no X2 figure is published).
    * ``drag_linear`` (0.22, 0.22, 0.44) N/(m/s): RotorPy's Hummingbird rotor drag
      ``k_d`` = 1.19e-4 and inflow ``k_z`` = 2.32e-4 kg/rad times the sum of the four
      hover rotor speeds (4 x 469 rad/s); ``drag_quadratic`` (0.005, 0.005, 0.01)
      N/(m/s)^2: RotorPy's Hummingbird parasitic ``c_Dx, c_Dy, c_Dz``.  Both in body
      axes, on the velocity relative to the air.
    * ``tilt_limit`` 35 deg: the controller's cap on the commanded thrust tilt (a
      common multirotor flight-controller setting; PX4's MPC_TILTMAX_AIR default is 45).

    ``time_scale`` s: the quadrotor flies the kinematic (paper) flight slowed by s:
    the reference at time t is the kinematic formula at t / s, frame k is at
    t_k = s k duration / frames (the whole flight lasts s * duration).  The paper's
    figure-8 (s = 1) peaks near 47 m/s at the centre (51.5 m/s and 1.9 g horizontal at
    the outer slots of the 16-drone rotating grid): holding 1.9 g alone needs a tilt of
    62 deg and the drag at 50 m/s (~24 N) another full weight, beyond the 35 deg tilt
    limit and an X2's ~16 m/s top speed.  The default s = 3 (a 90 s flight) peaks at
    17.2 m/s and 0.22 g; the default model flies it with a peak tilt of 24 deg in calm
    air (34 deg at 5 m/s mean wind with moderate turbulence), thrust-to-weight 4.0,
    rotors at most 4-5.3 N of 13 (bench/flight.py).

    ``rate`` Hz: physics and control rate (MuJoCo semi-implicit Euler, timestep 1 / rate).
    Controller gains (Lee, Leok, McClamroch 2010, mass- and inertia-normalised):
    ``position_gain`` 1/s^2, ``velocity_gain`` 1/s, ``attitude_gain`` 1/s^2,
    ``rate_gain`` 1/s.  ``camera``: ``gimbal`` (ideal pitch gimbal: the optical axis
    elevation equals the commanded pitch when the body is level in roll) or ``fixed``
    (body-fixed mount pitched ``mount_pitch`` degrees, negative = down).
    """

    mass: float = 1.325
    inertia: tuple[float, float, float] = (0.0366, 0.0254, 0.0605)
    rotor_offset: tuple[float, float] = (0.14, 0.18)
    thrust_min: float = 0.0
    thrust_max: float = 13.0
    yaw_coefficient: float = 0.0201
    motor_time_constant: float = 0.005
    drag_linear: tuple[float, float, float] = (0.22, 0.22, 0.44)
    drag_quadratic: tuple[float, float, float] = (0.005, 0.005, 0.01)
    tilt_limit: float = 35.0
    time_scale: float = 3.0
    rate: float = 200.0
    position_gain: float = 9.0
    velocity_gain: float = 6.0
    integral_gain: float = 1.0
    attitude_gain: float = 150.0
    rate_gain: float = 25.0
    camera: str = "gimbal"
    mount_pitch: float = -57.5
    wind: WindConfig = field(default_factory=WindConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)

    @property
    def arm_length(self) -> float:
        """Distance of each rotor from the centre of mass, metres."""
        return float((self.rotor_offset[0] ** 2 + self.rotor_offset[1] ** 2) ** 0.5)

    def __post_init__(self):
        require(self.mass > 0 and min(self.inertia) > 0, "quadrotor: mass and inertia must be > 0")
        require(min(self.rotor_offset) > 0, "quadrotor.rotor_offset: must be > 0 metres")
        require(0 <= self.thrust_min < self.thrust_max, "quadrotor: need 0 <= thrust_min < thrust_max (N)")
        require(4 * self.thrust_max > 1.2 * self.mass * 9.80665,
                "quadrotor.thrust_max: four rotors must lift at least 1.2 x the weight; raise it or lower mass")
        require(self.motor_time_constant > 0, "quadrotor.motor_time_constant: must be > 0 seconds")
        require(min(self.drag_linear) >= 0 and min(self.drag_quadratic) >= 0, "quadrotor: drag must be >= 0")
        require(0 < self.tilt_limit < 80, "quadrotor.tilt_limit: must be in (0, 80) degrees")
        require(self.time_scale > 0, "quadrotor.time_scale: must be > 0")
        require(self.rate >= 200, f"quadrotor.rate: must be >= 200 Hz, got {self.rate}")
        require(min(self.position_gain, self.velocity_gain, self.attitude_gain, self.rate_gain) > 0
                and self.integral_gain >= 0, "quadrotor: controller gains must be > 0 (integral >= 0)")
        require(self.camera in CAMERA_MOUNTS,
                f"quadrotor.camera: unknown mount {self.camera!r}; valid: {', '.join(CAMERA_MOUNTS)}")
        require(-90 <= self.mount_pitch <= 90, "quadrotor.mount_pitch: must be in [-90, 90] degrees")


@dataclass(frozen=True)
class SwarmConfig:
    """How the drones fly relative to each other (``trajectory.swarm``).

    ``mode``:

    * ``grid`` (default, the paper's): the rotating rows x cols grid of ``formation``
      around the centre path.
    * ``independent``: each drone flies its own seeded smooth path inside ``region``
      (x0, y0, x1, y1) m and ``altitude_range`` (low, high) m: per axis a sum of
      ``components`` sinusoids, x(tau) = c + sum_k a_k sin(2 pi tau / P_k + phi_k), with
      periods P_k uniform in ``period_range`` s, phases uniform, amplitudes summing to
      the half-extent (so the path never leaves the box).  Separation is guaranteed by
      check-and-redraw with the seeded generator: drone i's candidate is kept only if,
      at time samples h apart over the flight, its distance to every kept drone is at
      least ``min_separation`` + 2 |jitter.position| + (V_i + V_j) h / 2 (V the bound
      sum |a_k| 2 pi / P_k on each drone's speed, so between samples no pair can come
      closer than ``min_separation``), and its horizontal speed stays above
      ``min_speed`` m/s (its yaw follows its own heading); after 1000 rejected draws of
      one drone planning stops with an error (enlarge the region, lower the drone count
      or the separation).
    * ``leader_follower``: drone 0 (the leader) flies ``path``; follower i (row
      r = i // cols, column c = i % cols of ``formation``'s grid) aims at the slot
      r spacing[1] behind and c spacing[0] to the right of the leader in the leader's
      heading frame, through a first-order lag of time constant ``lag`` s: its
      reference obeys lag r' + r = slot(t) (as if it had always flown so, a pure
      function of time; see :mod:`swarmgen.flight.swarm`); its yaw follows the lagged
      heading.  Planning stops with an error if any two references come closer than
      ``min_separation`` (lower ``lag`` or widen ``formation.spacing``); the kinematic
      position jitter comes on top, as in the grid.

    Times (``period_range``, ``lag``) and speeds (``min_speed``) are on the kinematic
    clock; the quadrotor flies them slowed by ``quadrotor.time_scale``.
    """

    mode: str = "grid"
    region: tuple[float, float, float, float] = (-100.0, -100.0, 100.0, 100.0)
    altitude_range: tuple[float, float] = (40.0, 60.0)
    period_range: tuple[float, float] = (20.0, 60.0)
    components: int = 3
    min_separation: float = 5.0
    min_speed: float = 2.0
    lag: float = 1.0

    def __post_init__(self):
        require(self.mode in SWARM_MODES, f"swarm.mode: unknown mode {self.mode!r}; valid: {', '.join(SWARM_MODES)}")
        x0, y0, x1, y1 = self.region
        require(x0 < x1 and y0 < y1, "swarm.region: need x0 < x1 and y0 < y1 (metres)")
        lo, hi = self.altitude_range
        require(1.0 < lo <= hi, "swarm.altitude_range: need 1 < low <= high (metres)")
        require(0 < self.period_range[0] <= self.period_range[1], "swarm.period_range: need 0 < low <= high seconds")
        require(self.components >= 1, "swarm.components: must be >= 1")
        require(self.min_separation >= 0 and self.min_speed >= 0, "swarm: min_separation and min_speed must be >= 0")
        require(self.lag > 0, "swarm.lag: the followers' time constant must be > 0 seconds")


@dataclass(frozen=True)
class TrajectoryConfig:
    """Everything that decides where each drone's camera is at each frame.

    The flight lasts ``duration`` seconds (default: one full figure-8); frame k of
    n is at t = k * duration / n.  ``dynamics``: ``kinematic`` (the paper's formulas,
    default) or ``quadrotor`` (MuJoCo-simulated drones following the formation, see
    :class:`QuadrotorConfig`; frame k is then at t = time_scale * k * duration / n).
    ``swarm``: how the drones fly relative to each other (:class:`SwarmConfig`; the
    rotating grid by default).
    """

    drones: int = 16
    frames: int = 1400
    duration: float = 30.0
    path: PathConfig = field(default_factory=PathConfig)
    formation: FormationConfig = field(default_factory=FormationConfig)
    attitude: AttitudeConfig = field(default_factory=AttitudeConfig)
    jitter: JitterConfig = field(default_factory=JitterConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    dynamics: str = "kinematic"
    quadrotor: QuadrotorConfig = field(default_factory=QuadrotorConfig)
    swarm: SwarmConfig = field(default_factory=SwarmConfig)

    def __post_init__(self):
        require(self.dynamics in DYNAMICS,
                f"dynamics: unknown mode {self.dynamics!r}; valid: {', '.join(DYNAMICS)}")
        require(self.drones >= 1, f"drones: must be >= 1, got {self.drones}")
        require(self.frames >= 1, f"frames: must be >= 1, got {self.frames}")
        require(self.duration > 0, "duration: must be > 0 seconds")
        f = self.formation
        if f.rows and f.cols:
            require(f.rows * f.cols >= self.drones,
                    f"formation: {f.rows}x{f.cols} grid holds fewer than {self.drones} drones; "
                    "enlarge it or set rows/cols to 0")
