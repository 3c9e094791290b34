# The smallest real campaign (the tests render it): 4 runs = 2 scenes x 2 swarm sizes,
# 4 frames of 32x24 views each, 2 shards per run.  Renders in a few seconds.
name: tiny
seed: 11                          # campaign seed: every run's dataset seed derives from it and the run id
scene:                            # the built-in neighbourhood, on a small map
  neighborhood: {size: [200.0, 200.0]}
render: {frames_per_shard: 2}
base:                             # shared by every run (not part of the run ids)
  frames: 4
  resolution: [32, 24]
  amplitude: 40                   # figure-8 of +-40 m, inside the 200 m map
vary:
  - product: {scene_seed: [0, 1], drones: [3, 4]}
