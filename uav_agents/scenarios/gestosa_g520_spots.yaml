# The COMETS experiment at Gestosa (Serra da Lousã, near Coimbra, Portugal):
# a linear burn of a 100 m × 100 m shrub plot, ignited along its west edge,
# watched by an airship, an autonomous helicopter and a teleoperated helicopter.
# The origin is the plot's south-west corner (approximate coordinates).
# This variant holds what breaks fire segmenters on real thermal frames (issue 19): spot fires landing
# ahead of the front, sun-baked ground tens of kelvin warmer than the shade, and an oblique infrared
# camera on the heron with the cold sky across the top of its view.
name: gestosa_g520_spots
seed: 520
duration_s: 600
origin: {lat_deg: 40.1160, lon_deg: -8.2470, alt_m: 800.0}
terrain:
  extent_m: [-150, -150, 250, 250]
  resolution_m_per_px: 0.1
  slope: [0.0, 0.12]          # the hillside rises 12 % to the north: the plot's far edge is 12 m up
  ground_k: 305               # a sunny afternoon: bare soil up to 320 K (47 °C), grass in the shade 290 K
  ground_contrast_k: 30
fire:
  plot_m: [0, 0, 100, 100]
  fuel: shrub
  wind_speed_mps: 2.5
  wind_from_deg: 270          # from the west: the front runs east across the plot
  ignition_line_m: [[2, 5], [2, 95]]
  ignition_time_s: 10
  report_period_s: 20
  spot_fires:                 # embers carried ahead of the front by the wind
    - {enu_m: [45, 30], time_s: 40}
    - {enu_m: [60, 70], time_s: 55}
# Surveyed ground-control markers (3 m white squares with a black centre) around the plot, and two
# just inside its south edge, in marvin's view (the fire burns them when it gets there).
landmarks:
  - {name: sw, enu_m: [-6, -6]}
  - {name: se, enu_m: [106, -6]}
  - {name: ne, enu_m: [106, 106]}
  - {name: nw, enu_m: [-6, 106]}
  - {name: s, enu_m: [50, -8]}
  - {name: e, enu_m: [108, 50]}
  - {name: n, enu_m: [50, 108]}
  - {name: w, enu_m: [-8, 50]}
  - {name: sc, enu_m: [30, -25]}
  - {name: ec, enu_m: [125, 30]}
  - {name: s1, enu_m: [30, 3]}
  - {name: s2, enu_m: [70, 3]}
vehicles:
  - name: karma               # KARMA-like airship: slow, high, panoramic, drifting
    kind: airship
    start_enu_m: [50, -110, 160]
    telemetry_hz: 10
    radius_m: 6.0
    noise: {gps_sigma_gm_m: [2.0, 2.0, 4.0], gps_tau_s: 90, attitude_sigma_deg: [0.5, 0.5, 1.5]}
    cameras:
      - {name: visual, channel: visual, hfov_deg: 75, frame_hz: 2, tilt_deg: -50, has_pan_tilt: true,
         look_at_enu_m: [50, 50, 6]}
  - name: marvin              # MARVIN-like autonomous helicopter: close, hovering, vibrating
    kind: helicopter
    start_enu_m: [50, -20, 45]
    waypoints_enu_m: [[40, -20, 45], [60, -20, 45]]
    telemetry_hz: 20
    radius_m: 1.5
    cameras:
      - {name: visual, channel: visual, hfov_deg: 55, frame_hz: 5, vibration_deg: 0.4, has_pan_tilt: true,
         look_at_enu_m: [50, 25, 3]}
      - {name: ir, channel: ir, hfov_deg: 40, frame_hz: 5, vibration_deg: 0.4, has_pan_tilt: true,
         look_at_enu_m: [50, 25, 3]}
  - name: heron               # teleoperated helicopter: jerkier path, pan-tilt visual camera
    kind: teleoperated
    start_enu_m: [140, 50, 40]
    waypoints_enu_m: [[140, 20, 40], [140, 80, 40]]
    telemetry_hz: 20
    radius_m: 1.2
    cameras:
      - {name: visual, channel: visual, hfov_deg: 60, frame_hz: 4, has_pan_tilt: true, max_rate_dps: 40,
         look_at_enu_m: [50, 50, 6]}
      - {name: ir, channel: ir, hfov_deg: 60, frame_hz: 4, has_pan_tilt: true, max_rate_dps: 40,
         look_at_enu_m: [50, 50, 6]}
