name: mesh_carrier
description: a mesh obstacle of a fuzz case in the empty room
robot: mobile_iiwa
bounds:
  x: [-5.0, 5.0]
  y: [-5.0, 5.0]
configurations:
  corner: {base_x: -3.0, base_y: -3.0, base_yaw: 0.785}
obstacles:
- name: thing
  type: mesh
  file: LLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLLL.yaml
  scale: 1.0
  position: [0.0, 3.5, 0.5]
start: corner
goal:
  ee_position: [3.0, 2.5, 1.0]
planner: {name: rrtconnect, time_limit: 0.5, seed: 3}
