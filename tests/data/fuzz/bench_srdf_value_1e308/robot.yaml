urdf: panda.urdf
srdf: panda.srdf
planner: {motion_resolution: 0.02, clearance: 0.002}
