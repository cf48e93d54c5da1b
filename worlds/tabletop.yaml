# A cluttered tabletop for a fixed-base arm: the Franka Panda of example-robot-data
# (URDF + SRDF) reaches over and between objects on a table to a grasp pose.
name: tabletop
description: Panda on a table with clutter; end-effector goal with orientation
robot:
  urdf: $EXAMPLE_ROBOT_DATA/panda_description/urdf/panda.urdf
  srdf: $EXAMPLE_ROBOT_DATA/panda_description/srdf/panda.srdf
  base: fixed
  ee_frame: panda_hand
obstacles:
  - {name: table, type: box, size: [1.2, 1.4, 0.05], position: [0.35, 0.0, -0.03]}
  - {name: box_a, type: box, size: [0.12, 0.12, 0.3], position: [0.45, 0.05, 0.15]}
  - {name: box_b, type: box, size: [0.25, 0.08, 0.18], position: [0.35, -0.25, 0.09], orientation: {rpy: [0.0, 0.0, 0.4]}}
  - {name: can, type: cylinder, radius: 0.04, length: 0.22, position: [0.6, -0.1, 0.11]}
  - {name: bottle, type: capsule, radius: 0.035, length: 0.25, position: [0.3, 0.3, 0.16]}
  - {name: orange, type: sphere, radius: 0.05, position: [0.62, 0.25, 0.05]}
  - {name: mug, type: mesh, file: meshes/mug.stl, position: [0.5, 0.3, 0.06]}
  - {name: ball, type: mesh, file: meshes/ball.obj, scale: 1.0, position: [0.25, -0.45, 0.06]}
  - {name: shelf_top, type: box, size: [0.4, 1.0, 0.03], position: [0.65, 0.0, 0.7]}
start: default
goal:
  ee_position: [0.55, -0.3, 0.25]
  ee_orientation: {quaternion: [0.0, 1.0, 0.0, 0.0]}
planner:
  name: bi2rrtstar
  time_limit: 3.0
  seed: 4
  motion_resolution: 0.01
time_parameterization:
  velocity_scale: 0.5
