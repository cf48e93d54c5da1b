# Held-out (issue 12): the planar-base Panda crosses a cluttered floor.
name: panda_clutter
description: planar-base Panda across a floor with crates, pillars and a ball
robot:
  urdf: $EXAMPLE_ROBOT_DATA/panda_description/urdf/panda.urdf
  srdf: $EXAMPLE_ROBOT_DATA/panda_description/srdf/panda.srdf
  base: planar
  ee_frame: panda_hand
bounds: {x: [-2.5, 2.5], y: [-2.5, 2.5]}
obstacles:
  - {name: crate_a, type: box, size: [0.5, 0.5, 0.5], position: [-0.8, 0.3, 0.25]}
  - {name: crate_b, type: box, size: [0.6, 0.4, 0.7], position: [0.5, -0.6, 0.35], orientation: {rpy: [0, 0, 0.6]}}
  - {name: pillar, type: cylinder, radius: 0.15, length: 2.0, position: [0.2, 0.8, 1.0]}
  - {name: ball, type: sphere, radius: 0.25, position: [1.2, 0.4, 0.25]}
  - {name: shelf, type: box, size: [0.4, 1.0, 0.05], position: [1.9, -0.5, 0.8]}
start: {joints: {base_x: -1.9, base_y: -1.5, base_yaw: 0.5, panda_joint4: -2.0, panda_joint6: 2.0}}
goal: {joints: {base_x: 1.6, base_y: 1.6, base_yaw: -0.5, panda_joint2: 0.4, panda_joint4: -1.7, panda_joint6: 2.2}}
planner: {name: bi2rrtstar, time_limit: 3.0, seed: 13}
