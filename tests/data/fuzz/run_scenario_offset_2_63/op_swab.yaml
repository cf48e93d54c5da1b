name: op_swab
scenario:
  type: op_swab
  controllers: [vpznn, reference]
  accept: [reference]
  dt: 0.002
  eps0: 0.1
  eps1: 10.0
  eps2: 10.0
  k1: 10.0
  k2: 10.0
  mu: 0.01
  sigma: 10.0
  phantom:
    occ_point: [0.52, 0.11, 0.8]
    mouth_width: 0.05
    mouth_height: 0.04
    palate: [0.085, 0.0, 0.008]
    left_tonsil: [0.092, 0.017, -0.004]
    right_tonsil: [0.092, -0.017, -0.004]
  segment_durations: [0.2, 0.2]
  hold_start: 0.05
  hold_end: 0.05
  initial_offset: [0.0, 9223372036854775808, -0.003]
  initial_pressure: 30.0
  convergence_tolerance: 2.0e-05
  ee_error_bound: 0.0002
  occ_error_bound: 0.0005
