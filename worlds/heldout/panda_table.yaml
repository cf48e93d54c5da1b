# Held-out (issue 12): a Panda on a holonomic planar base drives up to a low
# table and reaches over it to a pose above its far half. No test tunes on it.
name: panda_table
description: planar-base Panda drives to a table and reaches over it
robot:
  urdf: $EXAMPLE_ROBOT_DATA/panda_description/urdf/panda.urdf
  srdf: $EXAMPLE_ROBOT_DATA/panda_description/srdf/panda.srdf
  base: planar
  ee_frame: panda_hand
bounds: {x: [-2.0, 3.0], y: [-2.0, 2.0]}
obstacles:
  - {name: table, type: box, size: [0.6, 1.2, 0.3], position: [1.6, 0.0, 0.15]}
  - {name: stool, type: cylinder, radius: 0.2, length: 0.45, position: [0.4, -0.8, 0.225]}
start: {joints: {base_x: -1.0, base_y: 0.5, base_yaw: 0.0, panda_joint4: -2.0, panda_joint6: 2.0}}
goal:
  ee_position: [1.6, 0.2, 0.55]
  ee_orientation: {quaternion: [0.0, 1.0, 0.0, 0.0]}
planner: {name: bi2rrtstar, time_limit: 3.0, seed: 11}
