# Held-out (issue 12): the planar-base Panda passes a 0.9 m doorway.
name: panda_door
description: planar-base Panda through a 0.9 m doorway
robot:
  urdf: $EXAMPLE_ROBOT_DATA/panda_description/urdf/panda.urdf
  srdf: $EXAMPLE_ROBOT_DATA/panda_description/srdf/panda.srdf
  base: planar
  ee_frame: panda_hand
bounds: {x: [-3.0, 3.0], y: [-2.5, 2.5]}
obstacles:
  - {name: wall_south, type: box, size: [0.15, 2.05, 1.5], position: [0.0, -1.475, 0.75]}
  - {name: wall_north, type: box, size: [0.15, 2.05, 1.5], position: [0.0, 1.475, 0.75]}
start: {joints: {base_x: -2.0, base_y: 1.2, base_yaw: 0.0, panda_joint4: -2.0, panda_joint6: 2.0}}
goal: {joints: {base_x: 2.0, base_y: -1.0, base_yaw: 1.0, panda_joint2: 0.5, panda_joint4: -1.5, panda_joint6: 2.0}}
planner: {name: bi2rrtstar, time_limit: 3.0, seed: 12}
