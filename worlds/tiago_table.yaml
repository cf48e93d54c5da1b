# TIAGo (PAL Robotics, example-robot-data's tiago_no_hand.urdf) drives on its two
# wheels from the middle of a room to a table and reaches over it. The base is a
# differential drive: the planner's holonomic edges are converted into turns in
# place and straight drives (hocil_plan.nonholonomic), which the wheels follow.
name: tiago_table
description: TIAGo drives to a table on its wheels and reaches over it
robot:
  urdf: $EXAMPLE_ROBOT_DATA/tiago_description/robots/tiago_no_hand.urdf
  base:
    type: differential
    wheel_joints: [wheel_left_joint, wheel_right_joint]
    wheel_radius: 0.0985         # the wheel links' collision cylinders
    half_track: 0.2022           # the wheel joints are 0.4044 m apart
    linear_velocity: 0.6         # m/s (TIAGo's own limit is 1 m/s)
    angular_velocity: 1.0        # rad/s
  ee_frame: arm_tool_link
bounds: {x: [-3.5, 2.5], y: [-2.5, 2.5]}
configurations:
  # PAL's "home" pose: the arm tucked beside the torso.
  home: {base_x: -2.5, base_y: 0.8, base_yaw: 0.0, arm_1_joint: 0.2, arm_2_joint: -1.34,
         arm_3_joint: -0.2, arm_4_joint: 1.94, arm_5_joint: -1.57, arm_6_joint: 1.37}
obstacles:
  - {name: table_top, type: box, size: [0.8, 1.2, 0.04], position: [1.2, 0.0, 0.73]}
  - {name: leg_a, type: box, size: [0.05, 0.05, 0.71], position: [0.85, 0.55, 0.355]}
  - {name: leg_b, type: box, size: [0.05, 0.05, 0.71], position: [0.85, -0.55, 0.355]}
  - {name: leg_c, type: box, size: [0.05, 0.05, 0.71], position: [1.55, 0.55, 0.355]}
  - {name: leg_d, type: box, size: [0.05, 0.05, 0.71], position: [1.55, -0.55, 0.355]}
  - {name: mug, type: cylinder, radius: 0.04, length: 0.1, position: [1.05, 0.25, 0.8]}
  - {name: box_on_table, type: box, size: [0.15, 0.2, 0.2], position: [1.3, -0.25, 0.85]}
  - {name: shelf, type: box, size: [0.4, 1.0, 1.6], position: [-1.0, -2.0, 0.8]}
start: home
goal:
  ee_position: [1.05, 0.0, 0.9]   # over the table, 0.2 m in from its near edge
planner:
  name: bi2rrtstar
  time_limit: 5.0
  seed: 1
time_parameterization:
  velocity_scale: 0.8
