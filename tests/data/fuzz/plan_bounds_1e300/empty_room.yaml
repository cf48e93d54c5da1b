name: empty_room
description: no obstacles; end-effector goal reached by IK
robot: mobile_iiwa
bounds:
  x: [-1.0e+300, 1.0e+300]
  y: [-5.0, 5.0]
configurations:
  corner: {base_x: -3.0, base_y: -3.0, base_yaw: 0.785}
start: corner
goal:
  ee_position: [3.0, 2.5, 1.0]
planner: {name: bi2rrtstar, time_limit: 2.0, seed: 3}
