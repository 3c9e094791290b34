# Rolling farmland (docs/terrain.md, docs/districts.md): the default rural district on
# 28 m of relief, with moving traffic.  Keys not given keep their defaults
# (scenes/rural.yaml).  Lengths in metres.
generator: rural               # scene generator (registry: neighborhood, downtown, rural, mixed)
seed: null                     # scene seed; null = use the dataset seed (swarmgen render --seed)
terrain:
  relief: 28.0                 # range of the ground height over the map (default 0 = flat)
  scale: 150.0                 # radius of the hills (Gaussian sigma 0.5..1 x scale)
  cell: 4.0                    # ground mesh vertex spacing (parcels in tiles of 10 x 10 cells)
traffic: moving                # vehicles drive the lanes, following the ground's height
