# Independent flight (CoPerception-UAVs style): 16 quadrotors, each on its own seeded
# smooth path inside a 200 m x 200 m box at 40-60 m, never closer than 5 m.
# Load with swarmgen.config.load_yaml(TrajectoryConfig, ...) or `swarmgen render --trajectory`.
# Keys not given keep the defaults of trajectories/lissajous_grid.yaml (docs/flight.md).

drones: 16
frames: 1400
duration: 30.0                # kinematic seconds; the quadrotor flies them in time_scale x 30 = 90 s
dynamics: quadrotor           # MuJoCo rigid bodies + SE(3) controller (kinematic: the formulas)

swarm:
  mode: independent
  region: [-100.0, -100.0, 100.0, 100.0]   # x0, y0, x1, y1 metres: every path stays inside
  altitude_range: [40.0, 60.0]             # metres above the datum (or the ground, path.altitude_reference: terrain)
  period_range: [20.0, 60.0]               # seconds (kinematic clock), periods of each drone's sinusoids
  components: 3                            # sinusoids per drone and axis
  min_separation: 5.0                      # metres, guaranteed between any two paths (check-and-redraw)
  min_speed: 2.0                           # m/s horizontal (kinematic clock): yaw follows each drone's heading

quadrotor:
  wind:
    mean: [4.0, 2.0, 0.0]     # m/s, world (east, north, up)
    turbulence: light         # MIL-F-8785C Dryden: none, light, moderate, severe
