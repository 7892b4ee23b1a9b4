# bench.scenarios --seed 7: 6 v 6 (0 unassigned), 20.9 km area, own edge, crossing assignment
name: gen-s7-022
area_half_width_km: 10.432
speed_mps: 200.0
altitude_m: 1000.0
max_time_s: 313
origin:
  lat_deg: 47.397742
  lon_deg: 8.545594
  alt_m: 488.0
rules:
  max_yaw_deg: 30.0
  min_segment_km: 0.5
  threat_radius_km: 3.0
  enemy_missile_range_km: 2.0
  strike_range_km: 3.0
  min_separation_km: 1.0
enemy_patrol:
  course_change_s: 50.0
own:
- id: UAV0
  sysid: 1
  x_km: -8.605
  y_km: 8.744
  heading_deg: 95.6
  target: ENEMY0
- id: UAV1
  sysid: 2
  x_km: -7.474
  y_km: -0.749
  heading_deg: -26.3
  target: ENEMY3
- id: UAV2
  sysid: 3
  x_km: -8.489
  y_km: -8.812
  heading_deg: 24.6
  target: ENEMY4
- id: UAV3
  sysid: 4
  x_km: -8.788
  y_km: 5.738
  heading_deg: -77.5
  target: ENEMY5
- id: UAV4
  sysid: 5
  x_km: -8.356
  y_km: -3.451
  heading_deg: -50.3
  target: ENEMY2
- id: UAV5
  sysid: 6
  x_km: -8.127
  y_km: 1.894
  heading_deg: 91.2
  target: ENEMY1
enemies:
- id: ENEMY0
  sysid: 101
  icao: 14721025
  callsign: ENEMY0
  x_km: 8.336
  y_km: -8.263
  heading_deg: -10.9
- id: ENEMY1
  sysid: 102
  icao: 14721026
  callsign: ENEMY1
  x_km: 7.937
  y_km: 0.563
  heading_deg: 34.7
- id: ENEMY2
  sysid: 103
  icao: 14721027
  callsign: ENEMY2
  x_km: -1.198
  y_km: 3.808
  heading_deg: -27.8
- id: ENEMY3
  sysid: 104
  icao: 14721028
  callsign: ENEMY3
  x_km: 5.846
  y_km: 0.68
  heading_deg: 20.5
- id: ENEMY4
  sysid: 105
  icao: 14721029
  callsign: ENEMY4
  x_km: 3.466
  y_km: 7.327
  heading_deg: 143.0
- id: ENEMY5
  sysid: 106
  icao: 14721030
  callsign: ENEMY5
  x_km: 6.665
  y_km: -2.589
  heading_deg: -83.7
