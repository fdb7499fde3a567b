# A short schedule for the virtual rig in scripts/demo (`brake-squeal rig --schedule`): drags
# on both sides of the model's squeal boundary (3.13 m/s at 1 MPa with paper.yaml) and of the
# demo truth's (ros_pkg/params/truth_example.yaml: about 2.1 m/s), then a stop through both.
# Units: speed m/s at the friction radius, pressure Pa, temperature degC, duration s.
name: rig_demo
description: >-
  Drags at 1.5, 2.5, 3.5 and 4.5 m/s and a stop from 5 to 1 m/s at 1 MPa: where the model and
  a brake that differs from it agree and where they do not.
sections:
  - name: drag
    kind: drag
    speed: [1.5, 2.5, 3.5, 4.5]
    pressure: [1.0e6]
    temperature: [100.0]
    duration: 1.5
  - name: stop
    kind: decel
    speed_from: [5.0]
    speed_to: [1.0]
    pressure: [1.0e6]
    temperature: [100.0]
    duration: 4.0
