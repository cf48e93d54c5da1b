"""Planning: world files, robot models, collision checking, BI²RRT*, IK and TOPPRA."""
