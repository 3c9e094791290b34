# Default flight: 16 drones in a rotating 4x4 grid following a 1:2 Lissajous figure-8.
# Equals swarmgen.config.TrajectoryConfig() (load with swarmgen.config.load_yaml).
# WORLD frame: x east, y north, z up, metres, ground at z = 0.

drones: 16          # number of drones (cameras) in the formation
frames: 1400        # frames in the flight; frame k is at t = k * duration / frames
duration: 30.0      # seconds of flight covered (30 s = one full figure-8)

path:                         # formation-centre path
  kind: lissajous             # only "lissajous" is supported
  amplitude: [100.0, 100.0]   # metres, half-extent of the path along world x and y
  freq: [1, 2]                # integer cycles of x and y per period (1:2 = figure-8)
  phase: [0.0, 0.0]           # radians, phase of x and y
  period: 30.0                # seconds, time of one full figure-8
  altitude: 50.0              # metres above the ground, mean centre altitude
  altitude_amplitude: 10.0    # metres, amplitude of the altitude oscillation
  altitude_period: 30.0       # seconds, period of the altitude oscillation

formation:                    # rows x cols grid around the centre
  rows: 0                     # grid rows (0 = near-square for the drone count)
  cols: 0                     # grid columns (0 = near-square for the drone count)
  spacing: [8.0, 16.0]        # metres between columns (grid x) and between rows (grid y)
  rotation_rate: 12.0         # degrees/second, counter-clockwise turn of the grid about the centre
  rotation_offset: 0.0        # degrees, grid angle at t = 0

attitude:                     # camera attitude before jitter
  pitch_range: [-70.0, -45.0] # degrees (negative = below the horizon), low/high of the pitch sweep
  pitch_period: 30.0          # seconds, period of the pitch sweep
  roll_by_column: 10.0        # degrees, +roll for right-half columns, -roll for the left half
  yaw_offset: 0.0             # degrees added to the path-tangent heading

jitter:                       # per-drone smooth bounded random perturbation (seeded)
  yaw: 10.0                   # degrees, bound on the yaw jitter
  pitch: 5.0                  # degrees, bound on the pitch jitter
  roll: 5.0                   # degrees, bound on the roll jitter
  position: [1.0, 1.0, 1.0]   # metres, bound on the x, y, z position jitter
  max_frequency: 0.2          # Hz, highest frequency of any jitter sinusoid
  components: 3               # sinusoids summed per drone and axis

camera:                       # pinhole camera
  width: 224                  # pixels
  height: 224                 # pixels
  fov: 90.0                   # degrees, horizontal field of view
  near: 0.5                   # metres, near clipping distance
  far: 1000.0                 # metres, far clipping distance
