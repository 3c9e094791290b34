# A downtown beside a suburb on one street grid (docs/districts.md, scene/mixed.py): the
# west half downtown (the downtown: block), the east half the neighbourhood's suburb
# (the neighborhood: block's lots, parks, commercial blocks and outskirts), the map and
# its streets the downtown's.  Keys not given keep their defaults.  Lengths in metres.
generator: mixed               # scene generator (registry: neighborhood, downtown, rural, mixed)
seed: null                     # scene seed; null = use the dataset seed (swarmgen render --seed)
downtown:
  size: [440.0, 440.0]         # the whole map; west of x = 0 downtown, east of it the suburb
neighborhood:
  cars_per_road_km: 25.0       # the suburb's traffic per street (shared among its lanes)
traffic: moving                # vehicles drive every lane of the grid
