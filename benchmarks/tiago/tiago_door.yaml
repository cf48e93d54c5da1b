# Issue 12 benchmark: TIAGo must drive through a 0.75 m door in a wall, from the
# west room to the east room, with the arm tucked. Start and goal are both 1.6 m
# north of the door, so the straight line between them crosses the wall. The
# base (0.54 m across the wheels' outer faces, 0.5 m chassis) leaves about
# 0.1 m on each side, and a differential drive has to line up with the door
# before it drives through.
name: tiago_door
description: TIAGo drives through a 0.75 m door (wall at x = 0)
robot:
  urdf: $EXAMPLE_ROBOT_DATA/tiago_description/robots/tiago_no_hand.urdf
  base:
    type: differential
    wheel_joints: [wheel_left_joint, wheel_right_joint]
    linear_velocity: 0.6
    angular_velocity: 1.0
  ee_frame: arm_tool_link
bounds: {x: [-3.0, 3.0], y: [-2.5, 2.5]}
configurations:
  west: {base_x: -2.0, base_y: 1.6, base_yaw: -0.3, arm_1_joint: 0.2, arm_2_joint: -1.34,
         arm_3_joint: -0.2, arm_4_joint: 1.94, arm_5_joint: -1.57, arm_6_joint: 1.37}
  east: {base_x: 2.0, base_y: 1.6, base_yaw: 1.2, arm_1_joint: 0.2, arm_2_joint: -1.34,
         arm_3_joint: -0.2, arm_4_joint: 1.94, arm_5_joint: -1.57, arm_6_joint: 1.37}
obstacles:
  - {name: wall_south, type: box, size: [0.12, 2.125, 2.2], position: [0.0, -1.4375, 1.1]}
  - {name: wall_north, type: box, size: [0.12, 2.125, 2.2], position: [0.0, 1.4375, 1.1]}
  - {name: lintel, type: box, size: [0.12, 0.75, 0.2], position: [0.0, 0.0, 2.1]}
  - {name: cabinet, type: box, size: [0.5, 0.9, 1.0], position: [-1.0, -1.9, 0.5]}
  - {name: bin, type: cylinder, radius: 0.2, length: 0.6, position: [1.2, -1.0, 0.3]}
start: west
goal: east
planner:
  name: bi2rrtstar
  time_limit: 10.0
  seed: 1
