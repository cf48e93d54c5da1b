# RAMIS "angle curve" task (thesis Sec. 2.2.4, Fig. 2.21): the tool tip follows
# a V (two 40 mm legs, 90 degree corner) below the RCM, stopping at the corner
# (one minimum-jerk law per leg). Run: hocil run worlds/scenarios/ramis_angle.yaml --out out/ramis_angle
name: ramis_angle
scenario:
  type: ramis
  task: angle
  angle:
    leg: 0.04          # m
    angle_deg: 90.0    # opening at the apex
  depth: 0.08
  rcm: [0.60, 0.0, 0.30]
  move_time: 6.0
  hold_time: 1.0
  dt: 0.001
  controllers: [vprnn, gradient_rnn, nullspace, reference, tnn]
  judged: [vprnn, reference, tnn]
  weights: {h0: 0.1, h1: 10, h2: 50, h3: 30, h4: 30, k1: 5, k2: 5}
  rnn_weights: {h0: 0.01, h1: 0.01, h2: 1, h3: 1, h4: 1, k1: 5, k2: 5}
  beta: 1000.0
  alpha: 10.0
  settle_time: 1.0
  ee_tolerance: 0.0002
  rcm_tolerance: 0.0005
