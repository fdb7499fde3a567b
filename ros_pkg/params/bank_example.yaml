# brake_squeal bank from `brake-squeal fit --fe-csv ros_pkg/params/fe_cea_example.csv`
# masses m1 = 1.2 kg, m2 = 1 kg; damping c1 = 0, c2 = 0 N s/m
# per mode: achieved coalescence frequency, Hopf point mu0, max real part at mu_re; RMS residuals (frequency, real part)
#   mode_9 (FE mode 9): 4055.139 Hz, mu0 0.442862, Re 160.275 1/s at mu 0.9; rms 3.1 Hz, 1.1 1/s (curve fit)
#     data: synthetic: invented for the example (the paper publishes only this mode's frequency at mu = 0.9)
#   mode_14 (FE mode 14): 5520.469 Hz, mu0 0.333908, Re 890.549 1/s at mu 0.9; rms 2.68 Hz, 8.55 1/s (curve fit)
#     data: synthetic: invented for the example (the paper publishes only this mode's frequency at mu = 0.9)
#   m7nd: 7168.600 Hz, mu0 0.400000, Re 713.410 1/s at mu 0.9; rms 0 Hz, 2.11e-07 1/s (direct fit)
#     data: paper Sec. 2.1 (three-target form): stable side marker, frequency not used
#     data: paper Sec. 2.1: Hopf point mu0 = 0.4, coalescence frequency 7168.6 Hz
#     data: paper Sec. 2.1: real part 713.41 1/s at mu = 0.9 (frequency 7213.0 Hz from its list, not used)
#   mode_31 (FE mode 31): 8415.239 Hz, mu0 0.382179, Re 520.281 1/s at mu 0.9; rms 8.83 Hz, 3.58 1/s (curve fit)
#     data: synthetic: invented for the example (the paper publishes only this mode's frequency at mu = 0.9)
#   mode_35 (FE mode 35): 9036.715 Hz, mu0 0.299993, Re 1442.807 1/s at mu 0.9; rms 2.69 Hz, 10.7 1/s (curve fit)
#     data: synthetic: invented for the example (the paper publishes only this mode's frequency at mu = 0.9)
#   mode_44 (FE mode 44): 11045.460 Hz, mu0 0.419213, Re 330.893 1/s at mu 0.9; rms 6.8 Hz, 2.7 1/s (curve fit)
#     data: synthetic: invented for the example (the paper publishes only this mode's frequency at mu = 0.9)
#   mode_46 (FE mode 46): 11196.426 Hz, mu0 0.360070, Re 1097.517 1/s at mu 0.9; rms 2.23 Hz, 4.9 1/s (curve fit)
#     data: synthetic: invented for the example (the paper publishes only this mode's frequency at mu = 0.9)
#   mode_49 (FE mode 49): 11477.424 Hz, mu0 0.411705, Re 639.146 1/s at mu 0.9; rms 11.5 Hz, 3.97 1/s (curve fit)
#     data: synthetic: invented for the example (the paper publishes only this mode's frequency at mu = 0.9)
brake_squeal_node:
  ros__parameters:
    mu_s: 0.4625
    mu_k: 0.025
    F_brake: 100.0
    friction_law: paper
    v_reg: 0.01
    v_stop: 0.01
    f_contact: 1.0
    mode_names:
    - mode_9
    - mode_14
    - m7nd
    - mode_31
    - mode_35
    - mode_44
    - mode_46
    - mode_49
    modes:
      mode_9:
        m1: 1.2
        m2: 1.0
        k1: 769392234.5738413
        k2: 657232660.7039777
        theta: 0.0002952700385099518
        c1: 0.0
        c2: 0.0
      mode_14:
        m1: 1.2
        m2: 1.0
        k1: 1387272633.0619144
        k2: 1250383660.8809423
        theta: 0.0041894072732366425
        c1: 0.0
        c2: 0.0
      m7nd:
        m1: 1.2
        m2: 1.0
        k1: 2365785127.8287716
        k2: 2086208002.352504
        theta: 0.0017653237684445125
        c1: 0.0
        c2: 0.0
      mode_31:
        m1: 1.2
        m2: 1.0
        k1: 3298248669.3390417
        k2: 2842998363.3656425
        theta: 0.0006433793873055088
        c1: 0.0
        c2: 0.0
      mode_35:
        m1: 1.2
        m2: 1.0
        k1: 3730776796.9737244
        k2: 3339256072.7847557
        theta: 0.0038444079519934556
        c1: 0.0
        c2: 0.0
      mode_44:
        m1: 1.2
        m2: 1.0
        k1: 5831240492.180972
        k2: 4773608885.170959
        theta: 0.00015508588750836716
        c1: 0.0
        c2: 0.0
      mode_46:
        m1: 1.2
        m2: 1.0
        k1: 5788050526.271325
        k2: 5075052212.992401
        theta: 0.0015771417086862971
        c1: 0.0
        c2: 0.0
      mode_49:
        m1: 1.2
        m2: 1.0
        k1: 6139257026.566277
        k2: 5285230852.891905
        theta: 0.0005528470313751424
        c1: 0.0
        c2: 0.0
