# Held-out (issue 12): mobile_iiwa across a cluttered floor to a pose over a crate.
name: iiwa_clutter
description: mobile_iiwa among crates and pillars, goal above a crate
robot: mobile_iiwa
bounds: {x: [-3.0, 3.0], y: [-3.0, 3.0]}
obstacles:
  - {name: crate_a, type: box, size: [0.6, 0.6, 0.6], position: [-1.0, 0.8, 0.3]}
  - {name: crate_b, type: box, size: [0.5, 0.7, 0.5], position: [0.6, -0.9, 0.25], orientation: {rpy: [0, 0, 0.4]}}
  - {name: pillar_a, type: cylinder, radius: 0.2, length: 2.2, position: [0.0, 0.6, 1.1]}
  - {name: pillar_b, type: cylinder, radius: 0.2, length: 2.2, position: [-0.3, -1.8, 1.1]}
  - {name: target_crate, type: box, size: [0.5, 0.5, 0.55], position: [2.2, 1.4, 0.275]}
start: {joints: {base_x: -2.2, base_y: -0.8, base_yaw: 0.3}}
goal:
  ee_position: [2.2, 1.4, 0.75]
planner: {name: bi2rrtstar, time_limit: 5.0, seed: 21}
