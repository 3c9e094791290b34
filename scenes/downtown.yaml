# The downtown district (docs/districts.md), equal to SceneConfig(generator="downtown").
# Lengths in metres, angles in degrees.  Unknown keys are errors.
generator: downtown            # scene generator (registry: neighborhood, downtown, rural, mixed)
seed: null                     # scene seed; null = use the dataset seed (swarmgen render --seed)
downtown:
  size: [440.0, 440.0]         # map extent x, y
  block: [80.0, 64.0]          # nominal block size between streets (jittered -20..+20 %)
  lane_width: 3.5              # width of one driving lane
  lanes_per_direction: 2       # driving lanes each way (carriageway = 2 x this x lane_width = 14 m)
  sidewalk_width: 4.0          # sidewalk rim of each block (street trees stand on it)
  kerb_height: 0.15            # blocks are raised slabs this high above the street
  building_width: [14.0, 30.0] # lot frontage range (a building fills its lot less 0.6-2.5 m margins)
  building_height: [12.0, 90.0]  # height range; buildings are taller towards the map centre
  stepped_fraction: 0.3        # share of stepped towers (podium, tower, maybe a crown)
  l_shape_fraction: 0.25       # share of L-shaped buildings (a bar and a lower wing)
  plaza_fraction: 0.15         # share of blocks that are plazas (paving, lawn beds, tree rows)
  parking_lot_fraction: 0.1    # share of lots that are surface parking with parked cars
  street_tree_spacing: 12.0    # spacing of street-tree slots along the sidewalks (80 % filled)
  cars_per_lane_km: 45.0       # in-lane vehicles per km of each lane
  truck_fraction: 0.1          # share of in-lane vehicles that are trucks
classes:                       # semantic class table, written into every shard
  - {id: 0, name: background, color: [0, 0, 0]}      # bare ground, parking, yards, crop fields, sky
  - {id: 1, name: building, color: [220, 60, 50]}    # houses, garages, large buildings
  - {id: 2, name: road, color: [128, 64, 128]}       # carriageways with lane marks, sidewalks, kerbs
  - {id: 3, name: vegetation, color: [60, 180, 60]}  # trees, hedges, lawns, parks, meadows
  - {id: 4, name: vehicle, color: [30, 90, 230]}     # cars and trucks, moving or parked
sun:                           # the sun of clear_noon (the older key; other conditions have their own)
  azimuth: 135.0               # degrees clockwise from north
  elevation: 50.0              # degrees above the horizon
  intensity: 0.8               # direct light
  ambient: 0.35                # sky light (what remains in shadow)
ground_texture_resolution: 0.25  # metres per texel of the painted ground map
condition: clear_noon          # time of day, sky, atmosphere (docs/conditions.md; list: swarmgen scene conditions)
conditions: []                 # entries added to the built-in condition table, or replacing one by name
visibility: null               # metres or inf, overriding the condition's (null: its own)
sun_azimuth: null              # degrees, overriding the condition's sun (null: its own)
sun_elevation: null
