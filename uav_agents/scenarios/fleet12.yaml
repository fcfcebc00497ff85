# Twelve UAVs of the three kinds over a larger burn, for scaling the image services out
# (`comets up --scenario fleet12 --workers N`): four airships high around the plot, four autonomous
# helicopters close over its south and north edges, four teleoperated helicopters on its flanks, each
# with a visual and an infrared camera. A 300 m x 300 m shrub plot on the Gestosa hillside, ignited along
# its west edge, the wind from the west. About 32 frames a second over the fleet, twice gestosa_g520's.
name: fleet12
seed: 1212
duration_s: 900
origin: {lat_deg: 40.1160, lon_deg: -8.2470, alt_m: 800.0}
terrain:
  extent_m: [-250, -250, 550, 550]
  resolution_m_per_px: 0.25
  slope: [0.0, 0.08]
fire:
  plot_m: [0, 0, 300, 300]
  fuel: shrub
  wind_speed_mps: 3.0
  wind_from_deg: 270
  ignition_line_m: [[3, 10], [3, 290]]
  ignition_time_s: 10
  report_period_s: 20
landmarks:
  - {name: sw, enu_m: [-8, -8]}
  - {name: se, enu_m: [308, -8]}
  - {name: ne, enu_m: [308, 308]}
  - {name: nw, enu_m: [-8, 308]}
  - {name: s, enu_m: [150, -10]}
  - {name: e, enu_m: [310, 150]}
  - {name: n, enu_m: [150, 310]}
  - {name: w, enu_m: [-10, 150]}
vehicles:
  # airships: slow, high, panoramic
  - name: karma
    kind: airship
    start_enu_m: [150, -180, 200]
    telemetry_hz: 10
    radius_m: 6.0
    cameras:
      - {name: visual, channel: visual, hfov_deg: 75, frame_hz: 1, tilt_deg: -45, has_pan_tilt: true, look_at_enu_m: [150, 150, 12]}
      - {name: ir, channel: ir, width_px: 320, height_px: 240, hfov_deg: 50, frame_hz: 1, tilt_deg: -45, has_pan_tilt: true, look_at_enu_m: [150, 150, 12]}
  - name: kappa
    kind: airship
    start_enu_m: [480, 150, 200]
    telemetry_hz: 10
    radius_m: 6.0
    cameras:
      - {name: visual, channel: visual, hfov_deg: 75, frame_hz: 1, tilt_deg: -45, has_pan_tilt: true, look_at_enu_m: [150, 150, 12]}
      - {name: ir, channel: ir, width_px: 320, height_px: 240, hfov_deg: 50, frame_hz: 1, tilt_deg: -45, has_pan_tilt: true, look_at_enu_m: [150, 150, 12]}
  - name: kilo
    kind: airship
    start_enu_m: [150, 480, 220]
    telemetry_hz: 10
    radius_m: 6.0
    cameras:
      - {name: visual, channel: visual, hfov_deg: 75, frame_hz: 1, tilt_deg: -45, has_pan_tilt: true, look_at_enu_m: [150, 150, 12]}
      - {name: ir, channel: ir, width_px: 320, height_px: 240, hfov_deg: 50, frame_hz: 1, tilt_deg: -45, has_pan_tilt: true, look_at_enu_m: [150, 150, 12]}
  - name: karat
    kind: airship
    start_enu_m: [-180, 150, 200]
    telemetry_hz: 10
    radius_m: 6.0
    cameras:
      - {name: visual, channel: visual, hfov_deg: 75, frame_hz: 1, tilt_deg: -45, has_pan_tilt: true, look_at_enu_m: [150, 150, 12]}
      - {name: ir, channel: ir, width_px: 320, height_px: 240, hfov_deg: 50, frame_hz: 1, tilt_deg: -45, has_pan_tilt: true, look_at_enu_m: [150, 150, 12]}
  # autonomous helicopters: close, hovering, vibrating
  - name: marvin
    kind: helicopter
    start_enu_m: [60, -25, 50]
    waypoints_enu_m: [[40, -25, 50], [80, -25, 50]]
    telemetry_hz: 20
    cameras:
      - {name: visual, channel: visual, hfov_deg: 55, frame_hz: 2, vibration_deg: 0.4, has_pan_tilt: true, look_at_enu_m: [60, 30, 3]}
      - {name: ir, channel: ir, width_px: 320, height_px: 240, hfov_deg: 40, frame_hz: 2, vibration_deg: 0.4, has_pan_tilt: true, look_at_enu_m: [60, 30, 3]}
  - name: merlin
    kind: helicopter
    start_enu_m: [200, -25, 50]
    waypoints_enu_m: [[180, -25, 50], [220, -25, 50]]
    telemetry_hz: 20
    cameras:
      - {name: visual, channel: visual, hfov_deg: 55, frame_hz: 2, vibration_deg: 0.4, has_pan_tilt: true, look_at_enu_m: [200, 30, 3]}
      - {name: ir, channel: ir, width_px: 320, height_px: 240, hfov_deg: 40, frame_hz: 2, vibration_deg: 0.4, has_pan_tilt: true, look_at_enu_m: [200, 30, 3]}
  - name: milan
    kind: helicopter
    start_enu_m: [60, 325, 75]
    waypoints_enu_m: [[40, 325, 75], [80, 325, 75]]
    telemetry_hz: 20
    cameras:
      - {name: visual, channel: visual, hfov_deg: 55, frame_hz: 2, vibration_deg: 0.4, has_pan_tilt: true, look_at_enu_m: [60, 270, 22]}
      - {name: ir, channel: ir, width_px: 320, height_px: 240, hfov_deg: 40, frame_hz: 2, vibration_deg: 0.4, has_pan_tilt: true, look_at_enu_m: [60, 270, 22]}
  - name: mika
    kind: helicopter
    start_enu_m: [200, 325, 75]
    waypoints_enu_m: [[180, 325, 75], [220, 325, 75]]
    telemetry_hz: 20
    cameras:
      - {name: visual, channel: visual, hfov_deg: 55, frame_hz: 2, vibration_deg: 0.4, has_pan_tilt: true, look_at_enu_m: [200, 270, 22]}
      - {name: ir, channel: ir, width_px: 320, height_px: 240, hfov_deg: 40, frame_hz: 2, vibration_deg: 0.4, has_pan_tilt: true, look_at_enu_m: [200, 270, 22]}
  # teleoperated helicopters: jerkier paths along the flanks
  - name: heron
    kind: teleoperated
    start_enu_m: [340, 80, 45]
    waypoints_enu_m: [[340, 40, 45], [340, 120, 45]]
    telemetry_hz: 20
    cameras:
      - {name: visual, channel: visual, hfov_deg: 60, frame_hz: 1, has_pan_tilt: true, max_rate_dps: 40, look_at_enu_m: [250, 80, 7]}
      - {name: ir, channel: ir, width_px: 320, height_px: 240, hfov_deg: 45, frame_hz: 1, has_pan_tilt: true, max_rate_dps: 40, look_at_enu_m: [250, 80, 7]}
  - name: harrier
    kind: teleoperated
    start_enu_m: [340, 220, 55]
    waypoints_enu_m: [[340, 180, 55], [340, 260, 55]]
    telemetry_hz: 20
    cameras:
      - {name: visual, channel: visual, hfov_deg: 60, frame_hz: 1, has_pan_tilt: true, max_rate_dps: 40, look_at_enu_m: [250, 220, 18]}
      - {name: ir, channel: ir, width_px: 320, height_px: 240, hfov_deg: 45, frame_hz: 1, has_pan_tilt: true, max_rate_dps: 40, look_at_enu_m: [250, 220, 18]}
  - name: hobby
    kind: teleoperated
    start_enu_m: [-40, 80, 40]
    waypoints_enu_m: [[-40, 40, 40], [-40, 120, 40]]
    telemetry_hz: 20
    cameras:
      - {name: visual, channel: visual, hfov_deg: 60, frame_hz: 1, has_pan_tilt: true, max_rate_dps: 40, look_at_enu_m: [40, 80, 6]}
      - {name: ir, channel: ir, width_px: 320, height_px: 240, hfov_deg: 45, frame_hz: 1, has_pan_tilt: true, max_rate_dps: 40, look_at_enu_m: [40, 80, 6]}
  - name: hawk
    kind: teleoperated
    start_enu_m: [-40, 220, 50]
    waypoints_enu_m: [[-40, 180, 50], [-40, 260, 50]]
    telemetry_hz: 20
    cameras:
      - {name: visual, channel: visual, hfov_deg: 60, frame_hz: 1, has_pan_tilt: true, max_rate_dps: 40, look_at_enu_m: [40, 220, 18]}
      - {name: ir, channel: ir, width_px: 320, height_px: 240, hfov_deg: 45, frame_hz: 1, has_pan_tilt: true, max_rate_dps: 40, look_at_enu_m: [40, 220, 18]}
