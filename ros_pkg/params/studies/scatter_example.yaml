# A Monte-Carlo parameter study (brake-squeal study --spec ...): pad-to-pad friction scatter,
# contact-stiffness tolerance and contact-angle scatter of the paper's mode, over a grid of
# speeds and pressures. Run: brake-squeal study --spec ros_pkg/params/studies/scatter_example.yaml
name: scatter_example
samples: 5000
seed: 1
parameters:                       # any model parameter; unlisted ones from --params
  mu_s: {dist: normal, mean: 0.4625, std: 0.02}
  k1:   {dist: uniform, low: 2.30e9, high: 2.43e9}
  theta: {dist: lognormal, median: 0.0018, sigma: 0.2}
operating_points: {speed: [0.5, 1.0, 2.0, 3.0, 4.0], pressure: [0.5e6, 1.0e6]}
criterion: linear                 # linear (the node's classifier) or transient (amplitude, slower)
