# One section per stage; profiles/*.yaml override only the keys that differ.
# Units are in the key names; sources of the physical values are in ../shared/SIM.md.

sim:
  seed: 20240927
  scale: 4                      # image resolutions and patch pixels divided by this
  sites: [quarry, trails, mossy, gravel, vegetation]
  world:
    size_m: 36.0                # each forest site is a square this wide
    resolution_m: 0.015         # raster cell; finer than the drone GSD at scale 4 (14.6 mm)
  drive:
    speed_mps: 1.5              # commanded speed (paper Sec. III-A)
    straight_s: 90.0            # straight driving per site
    idle_start_s: 6.0           # at rest before moving, while the drone already records
    idle_end_s: 2.0
    turn_rate_radps: 0.6        # skid-steer spot turns between runs
    accel_mps2: 0.6
    corrections_per_min: 1.5    # supervisor course corrections on straight runs
    margin_m: 3.0               # runs stay this far inside the site's edge
  site_origin:                  # WGS84 origin of the first site (Montmorency research forest)
    latitude_deg: 47.3216
    longitude_deg: -71.1473
    altitude_m: 670.0
  site_spacing_m: 400.0         # each next site's ENU origin lies this far east
  robot_start_unix_s: 1693400000.0   # robot clock at the first session (2023-08-30 UTC)
  campus:
    size_m: [90.0, 60.0]        # east x north
    resolution_m: 0.03
