# The README's default world: the mobile iiwa drives from a workbench, around a
# pillar that stands on the straight line and past a parked trolley and a hanging
# lamp, to place the end effector above a second bench.
name: default
description: mobile iiwa workshop run, bench to bench around a pillar
robot: mobile_iiwa é
bounds: {x: [-6.0, 6.0], y: [-4.0, 4.0]}
configurations:
  at_bench: {base_x: -4.5, base_y: -2.5, base_yaw: 0.0, iiwa_joint_2: 0.6, iiwa_joint_4: -1.4}
obstacles:
  - {name: bench_west, type: box, size: [0.8, 1.6, 0.9], position: [-4.5, -0.6, 0.45]}
  - {name: pillar, type: cylinder, radius: 0.5, length: 3.0, position: [0.2, -0.1, 1.5]}
  - {name: trolley, type: box, size: [1.2, 0.7, 1.1], position: [-1.2, 1.0, 0.55], orientation: {rpy: [0.0, 0.0, 0.3]}}
  - {name: bench_east, type: box, size: [0.8, 1.6, 0.9], position: [4.6, 2.2, 0.45]}
  - {name: lamp, type: sphere, radius: 0.3, position: [2.2, 1.0, 1.9]}
start: at_bench
goal:
  ee_position: [4.6, 2.2, 1.3]
planner:
  name: bi2rrtstar
  time_limit: 5.0
  seed: 0
  range: 1.5
