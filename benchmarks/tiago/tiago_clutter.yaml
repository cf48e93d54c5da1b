# Issue 12 benchmark: a cluttered room. TIAGo starts in one corner with the arm
# tucked, drives between chairs, crates, a bin, a pillar, a plant and a lamp,
# and reaches for a point over a low side table in the far corner.
name: tiago_clutter
description: TIAGo crosses a cluttered room and reaches over a side table
robot:
  urdf: $EXAMPLE_ROBOT_DATA/tiago_description/robots/tiago_no_hand.urdf
  base:
    type: differential
    wheel_joints: [wheel_left_joint, wheel_right_joint]
    linear_velocity: 0.6
    angular_velocity: 1.0
  ee_frame: arm_tool_link
bounds: {x: [-3.0, 3.0], y: [-3.0, 3.0]}
configurations:
  home: {base_x: -2.3, base_y: -2.3, base_yaw: 0.8, arm_1_joint: 0.2, arm_2_joint: -1.34,
         arm_3_joint: -0.2, arm_4_joint: 1.94, arm_5_joint: -1.57, arm_6_joint: 1.37}
obstacles:
  - {name: chair_a, type: box, size: [0.45, 0.45, 0.9], position: [-1.2, -1.0, 0.45], orientation: {rpy: [0, 0, 0.3]}}
  - {name: chair_b, type: box, size: [0.45, 0.45, 0.9], position: [-0.2, -2.0, 0.45], orientation: {rpy: [0, 0, -0.5]}}
  - {name: crate_a, type: box, size: [0.6, 0.6, 0.5], position: [0.3, -0.4, 0.25]}
  - {name: crate_b, type: box, size: [0.5, 0.8, 0.7], position: [-1.6, 0.6, 0.35], orientation: {rpy: [0, 0, 0.9]}}
  - {name: bin, type: cylinder, radius: 0.22, length: 0.7, position: [1.1, -1.5, 0.35]}
  - {name: pillar, type: cylinder, radius: 0.2, length: 2.5, position: [0.8, 0.9, 1.25]}
  - {name: plant, type: sphere, radius: 0.35, position: [-0.6, 1.9, 0.6]}
  - {name: lamp, type: capsule, radius: 0.05, length: 1.5, position: [1.9, 0.0, 0.8]}
  - {name: side_table, type: box, size: [0.6, 0.6, 0.5], position: [2.3, 2.3, 0.25]}
  - {name: vase, type: cylinder, radius: 0.06, length: 0.25, position: [2.45, 2.45, 0.625]}
start: home
goal:
  ee_position: [2.15, 2.1, 0.75]   # over the side table, beside the vase
planner:
  name: bi2rrtstar
  time_limit: 10.0
  seed: 1
