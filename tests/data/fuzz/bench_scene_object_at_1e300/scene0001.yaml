name: panda_shelf0001
robot_model_name: panda
robot_state:
  joint_state:
    name: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7, panda_finger_joint1, panda_finger_joint2]
    position: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.035, 0.035]
fixed_frame_transforms:
- header: {frame_id: panda_link0}
  child_frame_id: panda_link0
  transform:
    translation: [0, 0, 0]
    rotation: [0, 0, 0, 1]
allowed_collision_matrix:
  entry_names: [panda_hand, panda_leftfinger, panda_link0, panda_link1, panda_link2, panda_link3, panda_link4, panda_link5, panda_link6, panda_link7, panda_rightfinger]
  entry_values:
  - [false, true, false, false, false, true, true, true, true, true, true]
  - [true, false, false, false, false, true, true, false, true, true, true]
  - [false, false, false, true, true, true, true, false, false, false, false]
  - [false, false, true, false, true, true, true, false, false, false, false]
  - [false, false, true, true, false, true, true, false, false, false, false]
  - [true, true, true, true, true, false, true, true, true, true, true]
  - [true, true, true, true, true, true, false, true, true, true, true]
  - [true, false, false, false, false, true, true, false, true, true, false]
  - [true, true, false, false, false, true, true, true, false, true, true]
  - [true, true, false, false, false, true, true, true, true, false, true]
  - [true, true, false, false, false, true, true, false, true, true, false]
world:
  collision_objects:
  - header: {frame_id: panda_link0}
    id: board0
    primitives:
    - type: box
      dimensions: [0.36, 0.867677, 0.03]
    primitive_poses:
    - position: [1.0e+300, 1.0e+300, 1.0e+300]
      orientation: [0.0, 0.0, -0.170272, 0.985397]
  - header: {frame_id: panda_link0}
    id: board1
    primitives:
    - type: box
      dimensions: [0.36, 0.867677, 0.03]
    primitive_poses:
    - position: [0.790836, -0.281718, 0.500992]
      orientation: [0.0, 0.0, -0.170272, 0.985397]
  - header: {frame_id: panda_link0}
    id: board2
    primitives:
    - type: box
      dimensions: [0.36, 0.867677, 0.03]
    primitive_poses:
    - position: [0.790836, -0.281718, 0.822842]
      orientation: [0.0, 0.0, -0.170272, 0.985397]
  - header: {frame_id: panda_link0}
    id: back
    primitives:
    - type: box
      dimensions: [0.03, 0.867677, 0.700281]
    primitive_poses:
    - position: [0.960399, -0.342121, 0.487701]
      orientation: [0.0, 0.0, -0.170272, 0.985397]
  - header: {frame_id: panda_link0}
    id: side_left
    primitives:
    - type: box
      dimensions: [0.36, 0.03, 0.700281]
    primitive_poses:
    - position: [0.645252, -0.6904, 0.487701]
      orientation: [0.0, 0.0, -0.170272, 0.985397]
  - header: {frame_id: panda_link0}
    id: side_right
    primitives:
    - type: box
      dimensions: [0.36, 0.03, 0.700281]
    primitive_poses:
    - position: [0.93642, 0.126964, 0.487701]
      orientation: [0.0, 0.0, -0.170272, 0.985397]
  - header: {frame_id: panda_link0}
    id: can1
    primitives:
    - type: cylinder
      dimensions: [0.157946, 0.03238]
    primitive_poses:
    - position: [0.833023, -0.424073, 0.246534]
      orientation: [0.0, 0.0, 0.0, 1.0]
  - header: {frame_id: panda_link0}
    id: box2
    primitives:
    - type: box
      dimensions: [0.085501, 0.085501, 0.134886]
    primitive_poses:
    - position: [0.765222, -0.621353, 0.583434]
      orientation: [0.0, 0.0, -0.170272, 0.985397]
  - header: {frame_id: panda_link0}
    id: box3
    primitives:
    - type: box
      dimensions: [0.086196, 0.086196, 0.139697]
    primitive_poses:
    - position: [0.810321, -0.564841, 0.58584]
      orientation: [0.0, 0.0, -0.170272, 0.985397]
