name: doorway
description: the base passes a 1.2 m doorway in a wall at x = 0
robot: mobile_iiwa
bounds:
  x: [-5.0, 5.0]
  y: [-4.0, 4.0]
configurations:
  west: {base_x: -3.5, base_y: 2.0, base_yaw: 0.0}
  east: {base_x: 3.5, base_y: -2.0, base_yaw: 1.57, iiwa_joint_1: 0.8, iiwa_joint_4: -1.6}
obstacles:
- name: wall_south
  type: box
  size: [0.2, 3.4, 2.5]
  position: [0.0, -2.3, 1.25]
- name: wall_north
  type: box
  size: [0.2, 1.0e+308, 2.5]
  position: [0.0, 2.3, 1.25]
- name: lintel
  type: box
  size: [0.2, 1.2, 0.4]
  position: [0.0, 0.0, 2.3]
- name: crate
  type: box
  size: [0.8, 0.8, 0.8]
  position: [-2.0, -1.5, 0.4]
  orientation:
    rpy: [0.0, 0.0, 0.5]
- name: pillar
  type: cylinder
  radius: 0.25
  length: 2.5
  position: [2.0, 1.0, 1.25]
start: west
goal: east
planner: {name: bi2rrtstar, time_limit: 5.0, seed: 2, range: 1.5}
