# The thesis' obstacle scene (Sec. 2.3.5, Fig. 2.33): four cubes in the middle of
# the room, the end effector going from (-7.67, 2.65, 1.95) to (8.64, -3, 1.2) m.
# The thesis gives no cube sizes; here they are 2 m cubes centred at (+-1.1, +-1.1),
# so the four form a 4.2 m block with 0.2 m gaps, narrower than the 0.7 m base:
# the straight line between the end-effector targets (y = -0.17 at x = 0) is blocked
# and the base has to go around the block.
name: four_cubes
description: thesis Sec. 2.3.5 scene, four cubes block the straight path
robot: mobile_iiwa
bounds: {x: [-10.0, 10.0], y: [-6.0, 6.0]}
obstacles:
  - {name: cube_nw, type: box, size: [2.0, 2.0, 2.0], position: [-1.1, 1.1, 1.0]}
  - {name: cube_ne, type: box, size: [2.0, 2.0, 2.0], position: [1.1, 1.1, 1.0]}
  - {name: cube_sw, type: box, size: [2.0, 2.0, 2.0], position: [-1.1, -1.1, 1.0]}
  - {name: cube_se, type: box, size: [2.0, 2.0, 2.0], position: [1.1, -1.1, 1.0]}
start:
  ee_position: [-7.67, 2.65, 1.95]
goal:
  ee_position: [8.64, -3.0, 1.2]
planner:
  name: bi2rrtstar
  time_limit: 5.0
  seed: 1
  range: 2.0
time_parameterization:
  velocity_scale: 1.0
  acceleration_scale: 1.0
