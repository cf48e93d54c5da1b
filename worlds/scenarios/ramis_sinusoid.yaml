# RAMIS sine-curve task (thesis Sec. 2.2.4, Fig. 2.19): the tool tip tracks a
# sine below the RCM while the shaft passes through the incision, comparing the
# VPRNN (Table 2.3), the gradient RNN of [69], the null-space controller, the
# exact QP and the TNN (Sec. 2.3.4) on the same QP. Run: hocil run worlds/scenarios/ramis_sinusoid.yaml --out out/ramis_sinusoid
name: ramis_sinusoid
scenario:
  type: ramis
  task: sinusoid
  sinusoid:
    amplitude: 0.015   # m, across the path (x)
    length: 0.06       # m, along the path (y)
    cycles: 1.5
  depth: 0.08          # m, tip plane below the RCM
  rcm: [0.60, 0.0, 0.30]   # m, the incision (top of the patient box)
  move_time: 6.0       # s, minimum-jerk law
  hold_time: 1.0       # s, rest at the end
  dt: 0.001            # s, control period
  controllers: [vprnn, gradient_rnn, nullspace, reference, tnn]
  judged: [vprnn, reference, tnn]
  weights: {h0: 0.1, h1: 10, h2: 50, h3: 30, h4: 30, k1: 5, k2: 5}        # Table 2.3, VPRNN
  rnn_weights: {h0: 0.01, h1: 0.01, h2: 1, h3: 1, h4: 1, k1: 5, k2: 5}    # Table 2.3, RNN (h3, k2 ours)
  beta: 1000.0         # VPRNN gain of Eq. (2.61)
  alpha: 10.0          # 1/s, joint position-limit gain
  settle_time: 1.0     # s, steady-state window starts
  ee_tolerance: 0.0002   # m
  rcm_tolerance: 0.0005  # m
