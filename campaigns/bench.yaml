# The campaign of bench/campaign.py: 4 runs (2 scenes x 2 swarm sizes), 80 frames of
# 96x72 views, 8 shards per run (32 shard tasks, 3,200 views).
name: bench
seed: 3
scene:
  neighborhood: {size: [200.0, 200.0]}
render: {frames_per_shard: 10}
base:
  frames: 80
  resolution: [96, 72]
  amplitude: 40
vary:
  - product: {scene_seed: [0, 1], drones: [8, 12]}
