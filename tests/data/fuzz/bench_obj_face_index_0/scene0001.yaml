name: simple0001
robot_model_name: panda
robot_state:
  joint_state:
    name: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7, panda_finger_joint1, panda_finger_joint2]
    position: [0, -0.785, 0, -2.356, 0, 1.571, 0.785, 0.035, 0.035]
fixed_frame_transforms:
- header: {frame_id: panda_link0}
  child_frame_id: panda_link0
  transform:
    translation: [0, 0, 0]
    rotation: [0, 0, 0, 1]
allowed_collision_matrix:
  entry_names: [panda_hand, panda_link0]
  entry_values:
  - [false, true]
  - [true, false]
world:
  collision_objects:
  - header: {frame_id: panda_link0}
    id: table
    primitives:
    - type: box
      dimensions: [0.6, 1.0, 0.04]
    primitive_poses:
    - position: [0.6, 0.0, 0.1]
      orientation: [0, 0, 0, 1]
  - header: {frame_id: panda_link0}
    id: block
    primitives:
    - type: box
      dimensions: [0.06, 0.06, 0.3]
    primitive_poses:
    - position: [0.5, 0.0, 0.27]
      orientation: [0, 0, 0, 1]
  - header: {frame_id: panda_link0}
    id: fuzz_mesh
    meshes:
    - {resource: thing.obj}
    mesh_poses:
    - position: [0.0, -0.6, 0.1]
      orientation: [0, 0, 0, 1]
