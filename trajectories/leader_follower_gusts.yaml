# Leader-follower: drone 0 flies the figure-8, the other 8 hold slots of a 3 x 3 grid
# behind and to the right of it (formation.spacing) through a first-order lag of 1 s,
# in a 5 m/s wind with moderate turbulence, three 1-cosine gusts and a log wind profile.
# Load with swarmgen.config.load_yaml(TrajectoryConfig, ...) or `swarmgen render --trajectory`.

drones: 9
dynamics: quadrotor

formation:
  spacing: [8.0, 16.0]        # metres: columns to the right of the leader, rows behind it

swarm:
  mode: leader_follower
  lag: 1.0                    # seconds (kinematic clock; x quadrotor.time_scale in the physical flight)
  min_separation: 5.0         # metres; planning stops with an error if the lagged formation comes closer

quadrotor:
  wind:
    mean: [5.0, 0.0, 0.0]     # m/s at shear_height
    turbulence: moderate
    gusts: 3                  # MIL-F-8785C 1-cosine gusts, fronts crossing the origin at seeded times
    gust_amplitude: [3.5, 3.5, 3.0]   # m/s, (along the wind, across it, up)
    gust_length: [120.0, 120.0, 80.0] # metres, d_m (the gust rises over d_m and falls over d_m)
    shear: log                # MIL-F-8785C low-altitude profile ln(z / z0) / ln(z_ref / z0)
