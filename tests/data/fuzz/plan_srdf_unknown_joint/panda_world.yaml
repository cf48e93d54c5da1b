name: panda_carrier
description: the Panda's URDF and SRDF of a fuzz case
robot: {urdf: panda.urdf, srdf: panda.srdf, base: fixed, ee_frame: panda_hand}
obstacles:
- name: table
  type: box
  size: [1.2, 1.4, 0.05]
  position: [0.35, 0.0, -0.03]
- name: can
  type: cylinder
  radius: 0.04
  length: 0.22
  position: [0.6, -0.1, 0.11]
start: default
goal:
  ee_position: [0.55, -0.3, 0.25]
planner: {name: rrtconnect, time_limit: 0.5, seed: 4}
