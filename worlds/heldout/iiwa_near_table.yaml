# Held-out (issue 12): mobile_iiwa parks beside a table and reaches 11 cm above it,
# flange down, past a bottle.
name: iiwa_near_table
description: mobile_iiwa reaches 11 cm above a table, past a bottle
robot: mobile_iiwa
bounds: {x: [-3.0, 3.0], y: [-3.0, 3.0]}
obstacles:
  - {name: table, type: box, size: [0.8, 1.2, 0.75], position: [1.5, 0.0, 0.375]}
  - {name: bottle, type: cylinder, radius: 0.04, length: 0.3, position: [1.3, 0.25, 0.9]}
start: {joints: {base_x: -1.5, base_y: -1.0, base_yaw: 0.0}}
goal:
  ee_position: [1.35, -0.1, 0.86]
  ee_orientation: {quaternion: [0.0, 1.0, 0.0, 0.0]}
planner: {name: bi2rrtstar, time_limit: 5.0, seed: 23}
