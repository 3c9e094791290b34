# A suburb on an organic street network (docs/districts.md): the default neighbourhood
# with its grid grown into curved streets, T-junctions and cul-de-sacs with turning
# circles, lots and houses along the curves, traffic driving the curved lanes.
# Keys not given keep their defaults (scenes/neighborhood.yaml).  Lengths in metres.
generator: neighborhood        # scene generator (registry: neighborhood, downtown, rural, mixed)
seed: null                     # scene seed; null = use the dataset seed (swarmgen render --seed)
neighborhood:
  size: [440.0, 440.0]         # map extent x, y
  streets: organic             # street network: grid (the paper's, default) or organic
  block: [90.0, 60.0]          # spacing of the grid the network grows from (jittered ±20 %)
  road_width: 9.0              # carriageway width (two lanes)
  sidewalk_width: 2.0          # sidewalks along both sides, round every crossing and turning circle
  lot_width: [16.0, 24.0]      # lot frontage range along the (curved) street
  cars_per_road_km: 25.0       # in-lane vehicles per km of street (both lanes)
traffic: moving                # vehicles drive the curved lanes, U-turning in the cul-de-sacs
