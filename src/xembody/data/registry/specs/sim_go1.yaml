# xembody.sim: the simulated Go1-like quadruped, recorded by
# `xembody sim record --embodiment go1 --task <scene>` in the GNM layout.
name: sim_go1
format: gnm
domain: navigation
robot: simulated quadruped at heading level, camera bobbing with the trot (xembody.sim)
control_rate_hz: 4.0
description: >-
  Scripted expert (grid planner and pure pursuit at about 0.6 m/s) on the simulated Go1-like
  quadruped, whose forward camera heaves and pitches with the gait, in procedural scenes
  standing in for the GNM sub-datasets. One dataset per scene (sim_go1_<scene>: indoor,
  sidewalk, offroad, trail); the trail one is the default.
source:
  default_path: sim_go1_trail
  citation_key: xembody_sim
cameras:
  - {key: image, role: forward}
navigation:
  # the robot's mean step at 4 Hz, measured over the expert's runs in all four scenes
  metric_waypoint_spacing: 0.15
  # True where the expert's step was an excursion's held turn (xembody.sim writes it)
  drift_key: drift
frame_check:
  verified: true
  note: >-
    position [T, 2] and yaw [T] are the simulator's true poses of the body (x, y in metres, yaw
    counter-clockwise from +x; the camera's gait bob is not in them) written with the GNM
    writer; tests/sim/navigation/test_record.py reads them back with the GNM reader and
    compares the waypoint deltas with the true ones.
