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
  - - true
    - true
    - false
    - false
    - false
    - [true]
    - true
    - false
    - true
    - true
    - false
world:
  collision_objects:
  - header: {frame_id: panda_link0}
    id: board0
    primitives:
    - type: box
      dimensions: [0.36, 0.901527, 0.03]
    primitive_poses:
    - position: [0.837162, 0.065707, 0.03126]
      orientation: [0.0, 0.0, 0.039154, 0.999233]
  - header: {frame_id: panda_link0}
    id: board1
    primitives:
    - type: box
      dimensions: [0.36, 0.901527, 0.03]
    primitive_poses:
    - position: [0.837162, 0.065707, 0.332769]
      orientation: [0.0, 0.0, 0.039154, 0.999233]
  - header: {frame_id: panda_link0}
    id: board2
    primitives:
    - type: box
      dimensions: [0.36, 0.901527, 0.03]
    primitive_poses:
    - position: [0.837162, 0.065707, 0.638905]
      orientation: [0.0, 0.0, 0.039154, 0.999233]
  - header: {frame_id: panda_link0}
    id: board3
    primitives:
    - type: box
      dimensions: [0.36, 0.901527, 0.03]
    primitive_poses:
    - position: [0.837162, 0.065707, 0.973898]
      orientation: [0.0, 0.0, 0.039154, 0.999233]
  - header: {frame_id: panda_link0}
    id: back
    primitives:
    - type: box
      dimensions: [0.03, 0.901527, 0.972638]
    primitive_poses:
    - position: [1.016611, 0.079791, 0.502579]
      orientation: [0.0, 0.0, 0.039154, 0.999233]
  - header: {frame_id: panda_link0}
    id: side_left
    primitives:
    - type: box
      dimensions: [0.36, 0.03, 0.972638]
    primitive_poses:
    - position: [0.872433, -0.383674, 0.502579]
      orientation: [0.0, 0.0, 0.039154, 0.999233]
  - header: {frame_id: panda_link0}
    id: side_right
    primitives:
    - type: box
      dimensions: [0.36, 0.03, 0.972638]
    primitive_poses:
    - position: [0.801891, 0.515088, 0.502579]
      orientation: [0.0, 0.0, 0.039154, 0.999233]
  - header: {frame_id: panda_link0}
    id: can1
    primitives:
    - type: cylinder
      dimensions: [0.146933, 0.028163]
    primitive_poses:
    - position: [0.898623, 0.389368, 0.119726]
      orientation: [0.0, 0.0, 0.0, 1.0]
  - header: {frame_id: panda_link0}
    id: can2
    primitives:
    - type: cylinder
      dimensions: [0.162429, 0.03797]
    primitive_poses:
    - position: [0.793835, -0.082784, 0.127474]
      orientation: [0.0, 0.0, 0.0, 1.0]
  - header: {frame_id: panda_link0}
    id: box3
    primitives:
    - type: box
      dimensions: [0.088582, 0.088582, 0.089412]
    primitive_poses:
    - position: [0.792079, -0.074047, 0.392475]
      orientation: [0.0, 0.0, 0.039154, 0.999233]
  - header: {frame_id: panda_link0}
    id: can4
    primitives:
    - type: cylinder
      dimensions: [0.137492, 0.038898]
    primitive_poses:
    - position: [0.789896, 0.209327, 0.416515]
      orientation: [0.0, 0.0, 0.0, 1.0]
  - header: {frame_id: panda_link0}
    id: can5
    primitives:
    - type: cylinder
      dimensions: [0.1264, 0.03212]
    primitive_poses:
    - position: [0.816619, 0.348804, 0.717105]
      orientation: [0.0, 0.0, 0.0, 1.0]
