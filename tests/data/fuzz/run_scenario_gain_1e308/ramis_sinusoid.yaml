name: ramis_sinusoid
scenario:
  type: ramis
  task: sinusoid
  sinusoid: {amplitude: 0.015, length: 0.06, cycles: 1.5}
  depth: 0.08
  rcm: [0.6, 0.0, 0.3]
  move_time: 0.3
  hold_time: 0.05
  dt: 0.002
  controllers: [vprnn, reference]
  judged: [reference]
  weights: {h0: 0.1, h1: 1.0e+308, h2: 50, h3: 30, h4: 30, k1: 5, k2: 5}
  rnn_weights: {h0: 0.01, h1: 0.01, h2: 1, h3: 1, h4: 1, k1: 5, k2: 5}
  beta: 1000.0
  alpha: 10.0
  settle_time: 0.1
  ee_tolerance: 0.0002
  rcm_tolerance: 0.0005
