# OP-swab sampling with the 9-DOF rigid-flexible coupling robot (thesis Sec. 2.1.5, Fig. 2.12).
# Run:  hocil run worlds/scenarios/op_swab.yaml --out out/op_swab
# Every key below is optional (these are the defaults); see
# hocil_control/scenarios/op_swab.py for what each one means.
name: op_swab
scenario:
  type: op_swab
  controllers: [vpznn, gradient_rnn, reference, tnn]   # the first is drawn in the joint panels
  accept: [vpznn, reference, tnn]                      # must meet the error bounds below
  dt: 0.002              # control period, s
  # Eq. (2.22) weights, Eqs. (2.20)-(2.21) gains and the VP-ZNN gain, thesis Sec. 2.1.5
  eps0: 0.1
  eps1: 10.0
  eps2: 10.0
  k1: 10.0               # 1/s
  k2: 10.0               # 1/s
  mu: 0.01               # VP-ZNN, Eq. (2.28)
  sigma: 10.0            # Eq. (2.11), 1/s (not in the thesis)
  # W = I as in the thesis. With P in kPa the MPA's column is only ~0.3 mm/kPa, so the
  # minimum-norm solution hardly uses it; a small weight on P lets the MPA bend
  # (P from 5 to 79 kPa on this path, peak |qd|/limit 0.9 -> 0.4):
  # joint_weights: [1, 1, 1, 1, 1, 1, 1, 1, 1.0e-6]
  phantom:               # 1:1 adult oral cavity, metres
    occ_point: [0.52, 0.11, 0.80]       # centre of the mouth opening, world frame
    mouth_width: 0.050
    mouth_height: 0.040
    # targets as (depth, left, up) from the OCC point; depth along world +x
    palate: [0.085, 0.0, 0.008]
    left_tonsil: [0.092, 0.017, -0.004]
    right_tonsil: [0.092, -0.017, -0.004]
  segment_durations: [3.0, 3.0]  # palate -> left tonsil -> right tonsil, minimum jerk, s
  hold_start: 1.0        # s at the palate first (the convergence of Fig. 2.12d)
  hold_end: 0.5          # s at the right tonsil
  initial_offset: [0.0, 0.0, -0.003]    # start 3 mm below the palate target, m
  initial_pressure: 30.0 # kPa
  convergence_tolerance: 2.0e-5         # 0.02 mm, Fig. 2.12d
  ee_error_bound: 2.0e-4                # 0.2 mm, Table 2.1
  occ_error_bound: 5.0e-4               # 0.5 mm
