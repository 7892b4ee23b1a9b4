# yaml-language-server: $schema=planner.schema.json
# planner-service configuration (validated at start: an error names this file, the key and the
# reason, and the daemon exits 2). Units are in the key names; times are wall-clock seconds.

identity:                 # who the service is on the MAVLink network (a GCS-side component)
  sysid: 245
  compid: 190             # MAV_COMP_ID_MISSIONPLANNER; 0 is for targeting only

links:                    # MAVLink 2 endpoints, loopback only (put mavlink-router in front of radios)
  - url: udpin:127.0.0.1:14550   # bind here; answer whoever sends (uav-sim --out udp:127.0.0.1:14550)
    mission_timeout_s: 1.5       # wait for MISSION_REQUEST / MISSION_ACK / COMMAND_ACK (spec: 1.5)
    item_timeout_s: 0.25         # wait for each item on download (spec: 0.25)
    retries: 5                   # then the transfer fails with a timeout (spec: 5)
  # - url: udpout:127.0.0.1:14551  # a second link, e.g. a router port; radios want longer timeouts
  # A vehicle's transfers use the timing of the link it was last heard on (the first link's until
  # it is heard), looked up as each transfer starts.

autopilot_flavour: px4    # px4 | generic: the first waypoint is seq 0; ardupilot: seq 0 is home

origin:                   # WGS84 point under the planning frame's (0, 0); home of the missions
  lat_deg: 47.397742
  lon_deg: 8.545594
  alt_m: 488.0

own:                      # our UAVs: MAVLink system id (autopilot compid 1) and assigned target
  - {id: UAV0, sysid: 1, target: ENEMY0}
  - {id: UAV1, sysid: 2, target: ENEMY1}
  - {id: UAV2, sysid: 3, target: ENEMY2}
  - {id: UAV3, sysid: 4, target: ENEMY3}

enemies:                  # tracked by GLOBAL_POSITION_INT from a sysid and/or ADSB_VEHICLE by ICAO
  - {id: ENEMY0, sysid: 101, icao: 0xE0A001}
  - {id: ENEMY1, sysid: 102, icao: 0xE0A002}
  - {id: ENEMY2, sysid: 103, icao: 0xE0A003}
  - {id: ENEMY3, sysid: 104, icao: 0xE0A004}

planner:
  scenario: scenario-paper.yaml  # rules, speed, area, altitude and planner: section (relative path)
  seed: 1                 # the optimiser's random stream
  upload_tolerance_m: 25  # a plan whose waypoints all moved less than this is not re-uploaded
  # algorithm: fa         # inline keys override the scenario's (also: rules:, params:, speed_mps,
                          # area_half_width_km, altitude_m)
  # cycle_timeout_s: 3.0  # a cycle's plan not back within this (vehicle seconds like dt_s; default
                          # 3 x dt_s, never under 3 s of wall clock): the planning process is killed,
                          # the cycle uploads nothing, its standby spare plans the next one

dt_s: 1.0                 # RHC control horizon Δt: one snapshot, plan and upload per Δt

tracks:
  own_silent_s: 3.5       # a UAV not heard for this long leaves the plan (QGC's link-loss time)
  enemy_fresh_s: 1.5      # vehicle s: a report this old, ours or an enemy's, is fresh (only then is a strike seen)
  enemy_coast_s: 20.0     # vehicle s: a silent enemy is flown on, its radius growing by V x age;
                          # then it is lost: held where predicted, reported, never dropped
  first_reports_wait_s: 10.0  # vehicle s the first plan waits, from the first own UAV heard,
                          # for every vehicle to be heard;
                          # then it plans with what it has (an enemy struck before a restart
                          # is never heard again)
  max_speed_mps: 1000.0   # position reports faster than this are wild values and are rejected

fence:                    # each vehicle's geofence, read with the mission protocol (README "Geofence")
  refresh_s: 30.0         # re-read this often: no change signal the daemon can decode exists
  retry_min_s: 1.0        # a failed read is retried after this, doubling ...
  retry_max_s: 30.0       # ... up to this; the last good fence is kept meanwhile
  max_distance_km: 200.0  # a fence point further from the origin refuses that fence

control_socket: /run/planner-service/control.sock  # AF_UNIX, mode 0600, for `planner-service status`
log_level: INFO           # DEBUG | INFO | WARNING | ERROR
time_scale: 1.0           # vehicle seconds per wall second: 1 for aircraft; uav-sim's --speed for SITL

records:                  # flight records (README "Flight records"); no section: none kept
  dir: /var/log/planner-service  # systemd's LogsDirectory=; relative paths: to this file
  keep: 20                # tlog files kept (the oldest deleted as a new one starts)
  max_mb: 64              # a tlog this big goes on in <run>.part2.tlog, ...
# web:                    # the read-only live map in a browser (off when this section is absent)
#   listen: "127.0.0.1:8470"  # HOST:PORT, loopback only: the page has no authentication
#   allow_remote: false   # true serves a non-loopback address too (logged as a warning; README)
