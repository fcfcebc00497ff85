# A mission for the gestosa_g520 scenario: the airship surveys the plot, the autonomous helicopter
# watches the ignition line from close, the teleoperated one is told where to look at the plot from.
# `comets plan examples/missions/gestosa_g520.yaml` publishes it as mission/plan.
mission: demo
area_m: [0, 0, 100, 100]            # the 100 m plot: east_min, north_min, east_max, north_max
targets:
  - {name: plot, enu_m: [50, 50]}
  - {name: ignition-line, enu_m: [2, 50]}
uavs:
  - {name: karma, kind: airship, role: survey, altitude_m: 160}
  - {name: marvin, kind: helicopter, role: close_view, target: ignition-line, altitude_m: 45, standoff_m: 40}
  - {name: heron, kind: teleoperated, role: operator, target: plot, altitude_m: 40, standoff_m: 70}
