# brake_squeal: the paper's published final parameters (Sec. 3), SI units.
# Damping is not given in the paper; 0 reproduces its Table 3 (see README, errata).
brake_squeal_node:
  ros__parameters:
    m1: 1.2           # kg, generalised pad mass (normal mode Y)
    m2: 1.0           # kg, generalised disc mass (torsional mode X)
    k1: 2.3658e+9     # N/m, contact stiffness
    k2: 2.0858e+9     # N/m, disc torsional stiffness
    theta: 0.0018     # rad, friction surface angle
    c1: 0.0           # N s/m, pad damping
    c2: 0.0           # N s/m, disc damping
    mu_s: 0.4625      # -, static friction coefficient (Eq. 23)
    mu_k: 0.025       # s/m, negative friction-velocity slope (Eq. 23)
    F_brake: 100.0    # N, brake force
    friction_law: paper  # Eq. 23 as published (alternative: signed)
    v_reg: 0.01       # m/s, tanh regularisation of the signed law
    v_stop: 0.01      # m/s, friction fades out below this disc speed (disc stopped)
    f_contact: 1.0    # N, friction fades out below this brake force (brake released)
