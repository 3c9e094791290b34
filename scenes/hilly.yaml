# A hilly suburb with varied buildings (docs/terrain.md): the default neighbourhood on
# 24 m of relief, every roof style, garages, porches and per-building materials.
# Keys not given keep their defaults (scenes/neighborhood.yaml).  Lengths in metres.
generator: neighborhood        # terrain is laid under the neighbourhood only
seed: null                     # scene seed; null = use the dataset seed (swarmgen render --seed)
neighborhood:
  size: [440.0, 440.0]         # map extent x, y
  roof_styles: [gable, hip, flat, shed, mansard]  # drawn uniformly per house (default: gable, hip)
  garage_probability: 0.5      # chance of a garage at the end of a lot's driveway (default 0)
  porch_probability: 0.4       # chance of a porch on the street side of a house (default 0)
  varied_materials: true       # per-building wall/roof swatches and window patterns (default false)
terrain:
  relief: 24.0                 # range of the ground height over the map (default 0 = flat)
  scale: 110.0                 # radius of the hills (Gaussian sigma 0.5..1 x scale)
  cell: 4.0                    # ground mesh vertex spacing (tiles of 10 x 10 cells)
traffic: moving                # vehicles drive their lanes, following the ground's height
