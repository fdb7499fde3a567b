# brake_squeal: a TRUTH for the virtual rig (`brake-squeal rig --truth`): a brake that differs
# from the model the node runs (paper.yaml): mu_s 0.02 lower, both stiffnesses x 1.03 (its
# frequency +1.49 %, its Hopf point unchanged) and damping c1 = c2 = 20 N s/m (a sharp boundary:
# it squeals below about 2.1 m/s at 1 MPa, the model below 3.13 m/s). SI units.
brake_squeal_node:
  ros__parameters:
    m1: 1.2           # kg, generalised pad mass (normal mode Y)
    m2: 1.0           # kg, generalised disc mass (torsional mode X)
    k1: 2.436774e+9   # N/m, contact stiffness
    k2: 2.148374e+9   # N/m, disc torsional stiffness
    theta: 0.0018     # rad, friction surface angle
    c1: 20.0          # N s/m, pad damping
    c2: 20.0          # N s/m, disc damping
    mu_s: 0.4425      # -, static friction coefficient (Eq. 23)
    mu_k: 0.025       # s/m, negative friction-velocity slope (Eq. 23)
    F_brake: 100.0    # N, brake force
    friction_law: paper  # Eq. 23 as published (alternative: signed)
    v_reg: 0.01       # m/s, tanh regularisation of the signed law
    v_stop: 0.01      # m/s, friction fades out below this disc speed (disc stopped)
    f_contact: 1.0    # N, friction fades out below this brake force (brake released)
