# xembody.sim: the simulated Jackal-like skid-steer base, recorded by
# `xembody sim record --embodiment jackal --task <scene>` in the GNM layout.
name: sim_jackal
format: gnm
domain: navigation
robot: simulated four-wheel skid-steer base, forward camera (xembody.sim)
control_rate_hz: 4.0
description: >-
  Scripted expert (grid planner and pure pursuit at about 0.9 m/s) on the simulated
  Jackal-like base in procedural scenes standing in for the GNM sub-datasets. One dataset per
  scene (sim_jackal_<scene>: indoor, sidewalk, offroad, trail); the off-road one (RECON's
  stand-in) is the default.
source:
  default_path: sim_jackal_offroad
  citation_key: xembody_sim
cameras:
  - {key: image, role: forward}
navigation:
  # the robot's mean step at 4 Hz, measured over the expert's runs in all four scenes
  metric_waypoint_spacing: 0.22
  # True where the expert's step was an excursion's held turn (xembody.sim writes it)
  drift_key: drift
frame_check:
  verified: true
  note: >-
    position [T, 2] and yaw [T] are the simulator's true poses (x, y in metres, yaw
    counter-clockwise from +x) written with the GNM writer; tests/sim/navigation/test_record.py
    reads them back with the GNM reader and compares the waypoint deltas with the true ones.
