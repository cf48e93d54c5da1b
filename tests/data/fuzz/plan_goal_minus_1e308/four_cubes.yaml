name: four_cubes
description: thesis Sec. 2.3.5 scene, four cubes block the straight path
robot: mobile_iiwa
bounds:
  x: [-10.0, 10.0]
  y: [-6.0, 6.0]
obstacles:
- name: cube_nw
  type: box
  size: [2.0, 2.0, 2.0]
  position: [-1.1, 1.1, 1.0]
- name: cube_ne
  type: box
  size: [2.0, 2.0, 2.0]
  position: [1.1, 1.1, 1.0]
- name: cube_sw
  type: box
  size: [2.0, 2.0, 2.0]
  position: [-1.1, -1.1, 1.0]
- name: cube_se
  type: box
  size: [2.0, 2.0, 2.0]
  position: [1.1, -1.1, 1.0]
start:
  ee_position: [-7.67, 2.65, 1.95]
goal:
  ee_position: [8.64, -3.0, -1.0e+308]
planner: {name: bi2rrtstar, time_limit: 5.0, seed: 1, range: 2.0}
time_parameterization: {velocity_scale: 1.0, acceleration_scale: 1.0}
