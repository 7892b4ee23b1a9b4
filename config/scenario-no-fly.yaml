# yaml-language-server: $schema=scenario.schema.json
# The paper's engagement (Table 1) with two no-fly zones across the tracks UAV0 and UAV1 fly
# without them (see README "No-fly zones"). Otherwise as scenario-paper.yaml:
# the paper's engagement (Table 1) and constants. Local frame: km, x east, y north, origin at the
# centre of the 20 x 20 km area; headings in degrees counter-clockwise from +x (the paper's).
name: paper-4v4-no-fly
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

own:
  - {id: UAV0, sysid: 1, x_km: -9.8, y_km: -9.8, heading_deg: 45, target: ENEMY0}
  - {id: UAV1, sysid: 2, x_km: 9.8, y_km: -9.8, heading_deg: 135, target: ENEMY1}
  - {id: UAV2, sysid: 3, x_km: 9.8, y_km: 9.8, heading_deg: 225, target: ENEMY2}
  - {id: UAV3, sysid: 4, x_km: -9.8, y_km: 9.8, heading_deg: 315, target: ENEMY3}

enemies:
  - {id: ENEMY0, sysid: 101, icao: 0xE0A001, callsign: ENEMY0, x_km: 4.0, y_km: 4.0, heading_deg: 180}
  - {id: ENEMY1, sysid: 102, icao: 0xE0A002, callsign: ENEMY1, x_km: -4.0, y_km: 4.0, heading_deg: 270}
  - {id: ENEMY2, sysid: 103, icao: 0xE0A003, callsign: ENEMY2, x_km: -4.0, y_km: -4.0, heading_deg: 0}
  - {id: ENEMY3, sysid: 104, icao: 0xE0A004, callsign: ENEMY3, x_km: 4.0, y_km: -4.0, heading_deg: 90}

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
  decompose: true         # independent subproblems searched apart (planning/decompose.py) ...
  decompose_min_uavs: 17  # ... in cycles planning at least this many UAVs (joint below)
  deadline_fraction: 0.5  # the daemon's searches stop by this fraction of dt_s (anytime)
  threads: 2              # the cost kernel on two threads (the same results)

# Zones the UAVs must keep out of (exclusion, the default) or inside (inclusion: true), judged by
# the planner on the flown path (a constraint of the threat tier, planner.zone_margin_km clear)
# and by the referee on the flown tracks. Local km, or WGS84: circle {lat_deg, lon_deg,
# radius_m}, polygon vertices {lat_deg, lon_deg}.
no_fly:
  - name: chevron          # non-convex: a V whose notch faces UAV0, across its first turn north
    polygon: [[-9.0, -6.3], [-7.9, -7.6], [-8.3, -7.9], [-9.0, -7.0], [-9.9, -7.9], [-10.4, -7.6]]
  - name: tower            # across UAV1's first turn west (it reaches past the edge)
    circle: {x_km: 7.0, y_km: -9.6, radius_km: 1.0}
