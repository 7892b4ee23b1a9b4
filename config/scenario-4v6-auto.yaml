# yaml-language-server: $schema=scenario.schema.json
# 4 own UAVs against 6 enemies, all of them targets (issue 12): a UAV takes the next target after
# The paper's constants (Table 1). Local frame: km, x east, y north, origin at the
# The paper's engagement (Table 1) and constants. Local frame: km, x east, y north, origin at the
# centre of the 20 x 20 km area; headings in degrees counter-clockwise from +x (the paper's).
name: auto-4v6
area_half_width_km: 10.0
speed_mps: 200.0          # assumption 2: every aircraft, ours and theirs
altitude_m: 1000.0        # assumption 1: one flight level, metres above the origin
max_time_s: 300.0         # the referee ends an engagement still running then as "timeout"
# turn_rate_dps defaults to max_yaw_deg * speed / min_segment = 12 deg/s (see scenario.py)

origin:                   # WGS84 point under (0, 0); only the MAVLink boundary uses it
  lat_deg: 47.397742
  lon_deg: 8.545594
  alt_m: 488.0

rules:
  max_yaw_deg: 30.0       # eq. 1
  min_segment_km: 0.5     # eq. 2, S_min
  threat_radius_km: 3.0   # eq. 5, r_j: planning margin around non-target enemies
  enemy_missile_range_km: 2.0   # assumption 4: inside it an own UAV is lost
  strike_range_km: 3.0    # assumption 4: target within it = strike done
  min_separation_km: 1.0  # eq. 6, d_min (the paper gives no value)

enemy_patrol:             # assumption 5
  course_change_s: 50.0


assignment: auto          # planning/assignment.py: who hunts whom, from each snapshot
reassign_gain_s: 5.0      # seconds of the bound a new assignment must gain (hysteresis)

own:
  - {id: UAV0, sysid: 1, x_km: -9.8, y_km: -9.8, heading_deg: 45}
  - {id: UAV1, sysid: 2, x_km: 9.8, y_km: -9.8, heading_deg: 135}
  - {id: UAV2, sysid: 3, x_km: 9.8, y_km: 9.8, heading_deg: 225}
  - {id: UAV3, sysid: 4, x_km: -9.8, y_km: 9.8, heading_deg: 315}

enemies:
  - {id: ENEMY0, sysid: 101, icao: 0xE0A001, callsign: ENEMY0, x_km: 4.0, y_km: 4.0, heading_deg: 180}
  - {id: ENEMY1, sysid: 102, icao: 0xE0A002, callsign: ENEMY1, x_km: -4.0, y_km: 4.0, heading_deg: 270}
  - {id: ENEMY2, sysid: 103, icao: 0xE0A003, callsign: ENEMY2, x_km: -4.0, y_km: -4.0, heading_deg: 0}
  - {id: ENEMY3, sysid: 104, icao: 0xE0A004, callsign: ENEMY3, x_km: 4.0, y_km: -4.0, heading_deg: 90}
  - {id: ENEMY4, sysid: 105, icao: 0xE0A005, callsign: ENEMY4, x_km: 0.0, y_km: 6.0, heading_deg: 0}
  - {id: ENEMY5, sysid: 106, icao: 0xE0A006, callsign: ENEMY5, x_km: 0.0, y_km: -6.0, heading_deg: 180}

planner:                  # Table 2 and the decisions of DESIGN.md
  algorithm: ifa
  waypoints: 4            # m (Table 2's D per UAV)
  dt_s: 1.0               # RHC control horizon
  population: 100         # n
  iterations: 100         # t_max
  gamma: 1.0
  beta0: 1.0
  subgroup_fraction: 0.2  # C
  d_near: 10.0            # per mille of offset_bound_km, RMS over waypoints: 100 m here (firefly.py)
  offset_bound_km: 10.0
  weights: [0.2, 0.2, 0.3, 0.3]
