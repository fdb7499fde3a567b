# A J2521-STYLE noise matrix for `brake-squeal matrix`. It follows the published STRUCTURE of
# SAE J2521 (disc and drum brake dynamometer squeal noise matrix): bedding stops, then drag
# modules forward and backward and deceleration modules at temperature steps up and back down,
# a hot section and a final cold check. It is NOT the standard's licensed table: no number in
# it is taken from SAE J2521. The values are chosen for this minimal model (speeds at the
# friction radius spanning its squeal boundary, ~3.1 m/s at 1 MPa; 1 MPa -> 100 N with the
# default force_per_pascal). Edit it, or copy it and pass --schedule FILE.yaml.
#
# Units: speed m/s at the friction radius (negative = backward rotation), pressure Pa,
# temperature degC, duration s. Temperature enters through mu_s(T) when the parameter file
# has a table (mu_s_temperature_c, mu_s_table); with a flat table (the shipped parameter
# files) every temperature gives the same result.
# A section expands to the product of its lists (order: repeat, temperature, speed, pressure),
# times repeat; sections run in file order. 1909 applications, 6338 s of braking.
name: j2521_style
description: >-
  J2521-style noise matrix (the structure of SAE J2521 with values for the minimal model, not
  the standard's table): bedding, drag and deceleration modules at temperature steps up and
  down, backward drags and stops, hot section, fade stops, final cold check.
sections:
  # bedding-in stops before the matrix proper
  - name: bedding
    kind: decel
    speed_from: 6.0
    speed_to: 0.0
    pressure: 1.5e6
    temperature: 100
    duration: 5.0
    repeat: 30

  # --- temperature steps up: 50 ... 300 degC
  - name: drag_forward_heating
    kind: drag
    speed: [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0]
    pressure: [0.25e6, 0.5e6, 1.0e6, 1.5e6, 2.0e6, 2.5e6, 3.0e6]
    temperature: [50, 100, 150, 200, 250, 300]
    duration: 3.0
  - name: drag_backward_heating
    kind: drag
    speed: [-0.5, -1.0, -2.0, -3.0, -4.0]
    pressure: [0.25e6, 0.5e6, 1.0e6, 1.5e6, 2.0e6, 2.5e6, 3.0e6]
    temperature: [50, 100, 150, 200, 250, 300]
    duration: 3.0
  - name: decel_heating
    kind: decel
    speed_from: [3.0, 5.0, 7.0]
    speed_to: 0.0
    pressure: [0.25e6, 0.5e6, 1.0e6, 1.5e6, 2.0e6, 2.5e6, 3.0e6]
    temperature: [50, 100, 150, 200, 250, 300]
    duration: 4.0
    repeat: 2

  # --- hot section at 350 degC: stops, drags, fade stops
  - name: decel_hot
    kind: decel
    speed_from: [5.0, 8.0]
    speed_to: 0.0
    pressure: [1.0e6, 2.0e6, 3.0e6]
    temperature: 350
    duration: 5.0
    repeat: 5
  - name: drag_hot
    kind: drag
    speed: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    pressure: [1.0e6, 2.0e6, 3.0e6]
    temperature: 350
    duration: 3.0
    repeat: 3
  - name: fade
    kind: decel
    speed_from: 8.0
    speed_to: 1.0
    pressure: 3.0e6
    temperature: 400
    duration: 6.0
    repeat: 10

  # --- temperature steps down: 250 ... 50 degC
  - name: drag_forward_cooling
    kind: drag
    speed: [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0]
    pressure: [0.25e6, 0.5e6, 1.0e6, 1.5e6, 2.0e6, 2.5e6, 3.0e6]
    temperature: [250, 200, 150, 100, 50]
    duration: 3.0
  - name: drag_backward_cooling
    kind: drag
    speed: [-0.5, -1.0, -2.0, -3.0, -4.0]
    pressure: [0.25e6, 0.5e6, 1.0e6, 1.5e6, 2.0e6, 2.5e6, 3.0e6]
    temperature: [250, 200, 150, 100, 50]
    duration: 3.0
  - name: decel_cooling
    kind: decel
    speed_from: [3.0, 5.0, 7.0]
    speed_to: 0.0
    pressure: [0.25e6, 0.5e6, 1.0e6, 1.5e6, 2.0e6, 2.5e6, 3.0e6]
    temperature: [250, 200, 150, 100, 50]
    duration: 4.0
    repeat: 2
  - name: decel_backward
    kind: decel
    speed_from: [-1.0, -2.0]
    speed_to: 0.0
    pressure: [0.25e6, 0.5e6, 1.0e6, 1.5e6, 2.0e6, 2.5e6, 3.0e6]
    temperature: [50, 150, 250]
    duration: 2.0

  # --- final cold check at 30 degC
  - name: cold_drag
    kind: drag
    speed: [0.5, 1.0, 2.0, 3.0, 4.0, 5.0]
    pressure: [0.25e6, 0.5e6, 1.0e6, 1.5e6, 2.0e6, 2.5e6, 3.0e6]
    temperature: 30
    duration: 3.0
    repeat: 2
  - name: cold_decel
    kind: decel
    speed_from: [5.0, 7.0]
    speed_to: 0.0
    pressure: [0.25e6, 0.5e6, 1.0e6, 1.5e6, 2.0e6, 2.5e6, 3.0e6]
    temperature: 30
    duration: 4.0
    repeat: 3
