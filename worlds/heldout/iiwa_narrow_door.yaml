# Held-out (issue 12): mobile_iiwa through a 1.0 m doorway (base 0.7 m wide).
name: iiwa_narrow_door
description: mobile_iiwa through a 1.0 m doorway with a low lintel
robot: mobile_iiwa
bounds: {x: [-4.0, 4.0], y: [-3.0, 3.0]}
configurations:
  west: {base_x: -2.5, base_y: 1.5, base_yaw: 0.0}
  east: {base_x: 2.5, base_y: -1.0, base_yaw: -0.8, iiwa_joint_2: 0.6, iiwa_joint_4: -1.4}
obstacles:
  - {name: wall_south, type: box, size: [0.2, 2.5, 2.2], position: [0.0, -1.75, 1.1]}
  - {name: wall_north, type: box, size: [0.2, 2.5, 2.2], position: [0.0, 1.75, 1.1]}
  - {name: lintel, type: box, size: [0.2, 1.0, 0.6], position: [0.0, 0.0, 1.9]}
start: west
goal: east
planner: {name: bi2rrtstar, time_limit: 5.0, seed: 22}
