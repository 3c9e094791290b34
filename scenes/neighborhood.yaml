# The default procedural neighbourhood (equal to swarmgen's built-in SceneConfig()).
# Lengths in metres, angles in degrees.  Unknown keys are errors.
generator: neighborhood        # scene generator (registry: neighborhood, downtown, rural, mixed)
seed: null                     # scene seed; null = use the dataset seed (swarmgen render --seed)
neighborhood:
  size: [440.0, 440.0]         # map extent x, y (the flight spans ±100 m; cameras see ~±200 m)
  block: [90.0, 60.0]          # nominal block size between roads (jittered ±20 %)
  road_width: 9.0              # carriageway width (two lanes)
  sidewalk_width: 2.0          # sidewalk rim of each block
  kerb_height: 0.15            # blocks are raised slabs this high above the road
  lot_width: [16.0, 24.0]      # residential lot frontage range
  house_footprint: [8.0, 14.0] # house length/depth range
  house_height: [3.0, 7.0]     # wall height range (roof adds 1.5–3.5 m)
  large_building_fraction: 0.1 # share of blocks with large flat-roofed buildings and parking
  trees_per_lot: [0, 4]        # garden trees per lot
  street_tree_spacing: 14.0    # spacing of street-tree slots along sidewalks (55 % filled)
  hedge_probability: 0.4       # chance of a hedge along a lot's side boundary
  parked_car_probability: 0.5  # chance of a car on a driveway
  cars_per_road_km: 25.0       # traffic density in the lanes
  truck_fraction: 0.15         # share of vehicles that are trucks
  park_fraction: 0.12          # share of blocks that are parks
classes:                       # semantic class table, written into every shard
  - {id: 0, name: background, color: [0, 0, 0]}      # bare ground, driveways, parking, fields, sky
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
