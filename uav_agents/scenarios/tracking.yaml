# The airship watches a helicopter fly over textured terrain (no fire): the
# scenario of the tracking service and of camera orientation control.
name: tracking
seed: 7
duration_s: 300
origin: {lat_deg: 40.1160, lon_deg: -8.2470, alt_m: 800.0}
terrain:
  extent_m: [-200, -200, 200, 200]
  resolution_m_per_px: 0.1
vehicles:
  - name: karma
    kind: airship
    start_enu_m: [0, 0, 150]
    telemetry_hz: 10
    radius_m: 6.0
    cameras:
      - {name: visual, channel: visual, hfov_deg: 60, frame_hz: 5, tilt_deg: -90, has_pan_tilt: true,
         pan_limits_deg: [-170, 170], tilt_limits_deg: [-90, -20], max_rate_dps: 20}
  - name: marvin
    kind: helicopter
    start_enu_m: [-40, -30, 60]
    waypoints_enu_m: [[40, 30, 60], [-40, 30, 60], [40, -30, 60], [-40, -30, 60]]
    telemetry_hz: 20
    radius_m: 1.5
    cameras:
      - {name: visual, channel: visual, hfov_deg: 55, frame_hz: 2, tilt_deg: -60}
