# The rural district (docs/districts.md), equal to SceneConfig(generator="rural").
# Lengths in metres, angles in degrees.  Unknown keys are errors.
generator: rural               # scene generator (registry: neighborhood, downtown, rural, mixed)
seed: null                     # scene seed; null = use the dataset seed (swarmgen render --seed)
rural:
  size: [480.0, 480.0]         # map extent x, y (parcels tile it all)
  road_width: 7.0              # two-lane country roads
  loop_inset: 60.0             # the loop road's distance from the map edge
  corner_radius: [35.0, 70.0]  # radius range of the loop's four rounded corners
  bend_radius: [60.0, 120.0]   # radius range of the bends in the loop's sides and the cross road
  field_size: [40.0, 110.0]    # parcel side range (recursive splits of the map)
  farmsteads: [3, 5]           # number of farmstead parcels (house, barn, sheds, silo, yard)
  woods: [2, 4]                # number of wood parcels
  wood_radius: [20.0, 45.0]    # semi-axis range of a wood's stand of trees
  tree_line_probability: 0.35  # chance of a tree line along a parcel edge
  cars_per_road_km: 10.0       # in-lane vehicles per km of road (both lanes)
  truck_fraction: 0.3          # share of vehicles that are trucks (tractors, lorries)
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
