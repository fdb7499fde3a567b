# A study of the 8-mode example bank (--params ros_pkg/params/bank_example.yaml): friction
# scatter shared by every mode, and the contact stiffness of two modes scattered on their own.
name: bank_scatter_example
samples: 2000
seed: 2
parameters:
  mu_s: {dist: normal, mean: 0.4625, std: 0.02}
  mu_k: {dist: uniform, low: 0.02, high: 0.03}
  modes.m7nd.k1: {dist: uniform, low: 2.30e9, high: 2.43e9}
  modes.mode_35.k1: {dist: normal, mean: 3.73e9, std: 3.0e7}
operating_points: {speed: [0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0], pressure: [0.5e6, 1.0e6, 2.0e6]}
criterion: linear
