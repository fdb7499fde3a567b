# brake_squeal: the paper's parameters (paper.yaml) with damping c1 = c2 = 20 N s/m, the damping of
# the virtual rig's truth (truth_example.yaml): the model scripts/demo and tests/test_calibrate.py
# calibrate against it, so only mu_s and the stiffnesses' scale differ. SI units.
brake_squeal_node:
  ros__parameters:
    m1: 1.2           # kg, generalised pad mass (normal mode Y)
    m2: 1.0           # kg, generalised disc mass (torsional mode X)
    k1: 2.3658e+9     # N/m, contact stiffness
    k2: 2.0858e+9     # N/m, disc torsional stiffness
    theta: 0.0018     # rad, friction surface angle
    c1: 20.0          # N s/m, pad damping (the truth's, ros_pkg/params/truth_example.yaml)
    c2: 20.0          # N s/m, disc damping
    mu_s: 0.4625      # -, static friction coefficient (Eq. 23)
    mu_k: 0.025       # s/m, negative friction-velocity slope (Eq. 23)
    F_brake: 100.0    # N, brake force
    friction_law: paper  # Eq. 23 as published (alternative: signed)
    v_reg: 0.01       # m/s, tanh regularisation of the signed law
    v_stop: 0.01      # m/s, friction fades out below this disc speed (disc stopped)
    f_contact: 1.0    # N, friction fades out below this brake force (brake released)
