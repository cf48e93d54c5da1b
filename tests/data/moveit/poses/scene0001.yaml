# Round-trip scene of tests/test_bench_moveit.py, in the plain ROS YAML style
# (mappings for points and quaternions; integer primitive codes). Hand-checked
# against the Panda standing upright, q = (0, 0, 0, -0.1, 0, 1.5, 0): its arm
# column stays within about 0.12 m of the z axis between z = 0.2 and 0.8 m.
# Objects named hit_* touch that column, free_* do not, each differing from a
# hit_* only in the field the test checks (orientation order, cylinder
# [height, radius] order, frame).
name: poses
robot_state:
  joint_state:
    name: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7, panda_finger_joint1, panda_finger_joint2]
    position: [0, 0, 0, -0.1, 0, 1.5, 0, 0.035, 0.035]
fixed_frame_transforms:
  - header: {frame_id: world}
    child_frame_id: table
    transform:
      translation: {x: 0.5, y: 0.0, z: 0.0}
      rotation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}
world:
  collision_objects:
    # A 0.1 m cube on the arm's axis at z = 0.5: hit.
    - header: {frame_id: panda_link0}
      id: hit_cube
      primitives: [{type: 1, dimensions: [0.1, 0.1, 0.1]}]
      primitive_poses: [{position: {x: 0.0, y: 0.0, z: 0.5}, orientation: {x: 0, y: 0, z: 0, w: 1}}]
    # The same cube 0.5 m in front: free.
    - header: {frame_id: panda_link0}
      id: free_cube
      primitives: [{type: 1, dimensions: [0.1, 0.1, 0.1]}]
      primitive_poses: [{position: {x: 0.5, y: 0.0, z: 0.5}, orientation: {x: 0, y: 0, z: 0, w: 1}}]
    # A 0.6 m rod along its local x at y = 0.3: unrotated it spans x in [-0.3, 0.3]
    # at y = 0.3 (free) ...
    - header: {frame_id: panda_link0}
      id: free_rod
      primitives: [{type: box, dimensions: [0.6, 0.02, 0.02]}]
      primitive_poses: [{position: {x: 0.0, y: 0.3, z: 0.5}, orientation: {x: 0, y: 0, z: 0, w: 1}}]
    # ... turned 90 deg about z ((x, y, z, w) = (0, 0, sin 45, cos 45)) it spans
    # y in [0, 0.6] at x = 0 and reaches the axis: hit. Read as (w, x, y, z) it
    # would turn about (0, 1, 1) instead and miss.
    - header: {frame_id: panda_link0}
      id: hit_rod
      primitives: [{type: box, dimensions: [0.6, 0.02, 0.02]}]
      primitive_poses: [{position: {x: 0.0, y: 0.3, z: 0.5}, orientation: {x: 0, y: 0, z: 0.70710678, w: 0.70710678}}]
    # A cylinder [height, radius] = [0.02, 0.3] centred 0.3 m in front: a disc
    # reaching the axis: hit. As [radius, height] it would be a thin rod: free.
    - header: {frame_id: panda_link0}
      id: hit_disc
      primitives: [{type: 3, dimensions: [0.02, 0.3]}]
      primitive_poses: [{position: {x: 0.3, y: 0.0, z: 0.5}, orientation: {x: 0, y: 0, z: 0, w: 1}}]
    # A cube at x = -0.5 in the frame "table", which is 0.5 m in front of the
    # robot: on the axis in the world: hit.
    - header: {frame_id: table}
      id: hit_framed
      primitives: [{type: box, dimensions: [0.1, 0.1, 0.1]}]
      primitive_poses: [{position: {x: -0.5, y: 0.0, z: 0.6}, orientation: {x: 0, y: 0, z: 0, w: 1}}]
    # An object pose (newer MoveIt) composed with the primitive pose: the sphere
    # ends up 0.45 m in front: free.
    - header: {frame_id: panda_link0}
      id: free_ball
      pose: {position: {x: 0.45, y: 0.0, z: 0.0}, orientation: {x: 0, y: 0, z: 0, w: 1}}
      primitives: [{type: 2, dimensions: [0.05]}]
      primitive_poses: [{position: {x: 0.0, y: 0.0, z: 0.4}, orientation: {x: 0, y: 0, z: 0, w: 1}}]
