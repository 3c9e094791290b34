# A paper-like generalisation study: the paper's flight (16 drones in a rotating 4x4 grid,
# 1400 frames of 224x224, 22,400 views) over ten procedural neighbourhoods, plus held-out
# swarm sizes and altitudes on the two test scenes.  Train on scene_seed 0-7, test on 8-9
# (SwarmDataset filters on run parameters).  `swarmgen campaign plan` shows 20 runs,
# 453,600 views, ~125 GB and ~1.4 h on one 2-core machine (~9 min on ten).
name: generalisation
seed: 2026
scene: ../scenes/neighborhood.yaml            # relative to this file
trajectory: ../trajectories/lissajous_grid.yaml
render: {frames_per_shard: 50}
vary:
  - product: {scene_seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]}           # 16 drones, the paper's flight
  - product: {scene_seed: [8, 9], drones: [9, 25]}                  # swarm sizes never trained on
  - product: {scene_seed: [8, 9], altitude: [35.0, 70.0]}           # lower and higher flights
  - runs:                                                           # a wider grid and a steeper camera
      - {scene_seed: 8, spacing: [12, 24]}
      - {scene_seed: 9, pitch: [-85, -60]}
