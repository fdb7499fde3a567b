# A schedule that identifies a brake (`brake-squeal calibrate`, scripts/demo, tests/test_calibrate.py):
# drags spanning the squeal boundary of ros_pkg/params/truth_example.yaml (about 2.11 m/s at any
# pressure) and of the model it is calibrated from (paper.yaml with c1 = c2 = 20: about 2.91 m/s),
# densest near the truth's, at two pressures, and three stops. The 5 applications of rig_demo.yaml
# leave mu_s within about +-0.02: too few to identify anything.
# Units: speed m/s at the friction radius, pressure Pa, temperature degC, duration s.
name: rig_calibrate
description: >-
  Drags at 1.5-3.6 m/s (dense at 1.95-2.3 m/s) at 0.7 and 1.3 MPa and three decelerations:
  the squeal boundary of a brake, resolved to about 0.1 m/s (mu_s to about 0.003).
sections:
  - name: drag
    kind: drag
    speed: [1.5, 1.8, 1.95, 2.05, 2.17, 2.3, 2.45, 2.6, 2.8, 3.2, 3.6]
    pressure: [0.7e6, 1.3e6]
    temperature: [100.0]
    duration: 0.6
  - name: stop_high
    kind: decel
    speed_from: [3.4]
    speed_to: [2.4]
    pressure: [1.0e6]
    temperature: [100.0]
    duration: 1.0
  - name: stop_low
    kind: decel
    speed_from: [2.8]
    speed_to: [2.25]
    pressure: [1.0e6]
    temperature: [100.0]
    duration: 1.0
  - name: stop_through
    kind: decel
    speed_from: [3.0]
    speed_to: [1.5]
    pressure: [1.0e6]
    temperature: [100.0]
    duration: 1.5
