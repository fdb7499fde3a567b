# brake_squeal parameters from `brake-squeal fit --method direct`
# targets: coalescence 7168.6 Hz, mu0 0.4, Re(mu=0.9) 713.41 1/s
# achieved: 7168.600000 Hz, mu0 0.400000000, Re 713.410000 1/s
brake_squeal_node:
  ros__parameters:
    m1: 1.2
    m2: 1.0
    k1: 2365785127.8287535
    k2: 2086208002.352519
    theta: 0.0017653237684450566
    c1: 0.0
    c2: 0.0
    mu_s: 0.4625
    mu_k: 0.025
    F_brake: 100.0
    friction_law: paper
    v_reg: 0.01
    v_stop: 0.01
    f_contact: 1.0
