# Lab-scale planar r-CDPR for demos and the closed-loop simulation.
#
# Why these numbers (a typical university rig, table-top, platform on air bearings):
# - Frame 2 m x 2 m: the size of common planar CDPR test rigs (1-3 m), fits a lab table.
# - Platform 0.4 m x 0.3 m aluminium plate with electronics, 2 kg; inertia of a uniform plate
#   m (w^2 + h^2) / 12 = 0.0417 kg m^2. It floats on air bearings, so gravity acts out of the
#   plane (gravity: [0, 0]); set gravity: [0, -9.81] for a vertical rig.
# - Cables: Dyneema 1.5 mm. T_min = 0.5 N keeps them taut (no sag) and winch encoders meaningful;
#   T_max = 100 N is a 1 N m winch motor on a 10 mm-radius drum, well below the rope's ~2 kN
#   breaking load.
# - Sliders: belt-driven linear axes (GT2 belt, 12.2 mm pulley, NEMA 23 stepper, ~1.2 N m
#   holding torque -> ~100 N peak); +-40 N continuous leaves margin for acceleration. Carriage
#   1.5 kg, rail friction ~8 N s/m. Each rail spans its full edge, minus 0.05 m of end stops.
# - Platform damping (air bearing drag) 2 N s/m, 0.05 N m s/rad.
name: lab_4prpr
description: >-
  2 m lab rig: 0.5-100 N cables, +-40 N belt-driven sliders on the top and bottom edges,
  2 kg platform on air bearings.
frame: {width: 2.0, height: 2.0}
platform: {width: 0.4, height: 0.3, mass: 2.0, inertia: 0.0417, linear_damping: 2.0, angular_damping: 0.05}
gravity: [0.0, 0.0]
chains:
  - name: chain1
    joints:
      - {name: slider1, type: P, status: active, force: [-40.0, 40.0], mass: 1.5, damping: 8.0,
         rail: {origin: [0.0, 1.0], direction: [1.0, 0.0], travel: [-0.95, 0.95], home: 0.95}}
      - {name: pivot1, type: R, status: passive}
      - {name: cable1, type: P, status: active, tension: [0.5, 100.0], length: [0.05, 3.0]}
      - {name: contact1, type: R, status: passive, attachment: [0.2, 0.15]}
  - name: chain2
    joints:
      - {name: slider2, type: P, status: active, force: [-40.0, 40.0], mass: 1.5, damping: 8.0,
         rail: {origin: [0.0, 1.0], direction: [1.0, 0.0], travel: [-0.95, 0.95], home: -0.95}}
      - {name: pivot2, type: R, status: passive}
      - {name: cable2, type: P, status: active, tension: [0.5, 100.0], length: [0.05, 3.0]}
      - {name: contact2, type: R, status: passive, attachment: [-0.2, 0.15]}
  - name: chain3
    joints:
      - {name: slider3, type: P, status: active, force: [-40.0, 40.0], mass: 1.5, damping: 8.0,
         rail: {origin: [0.0, -1.0], direction: [1.0, 0.0], travel: [-0.95, 0.95], home: -0.95}}
      - {name: pivot3, type: R, status: passive}
      - {name: cable3, type: P, status: active, tension: [0.5, 100.0], length: [0.05, 3.0]}
      - {name: contact3, type: R, status: passive, attachment: [-0.2, -0.15]}
  - name: chain4
    joints:
      - {name: slider4, type: P, status: active, force: [-40.0, 40.0], mass: 1.5, damping: 8.0,
         rail: {origin: [0.0, -1.0], direction: [1.0, 0.0], travel: [-0.95, 0.95], home: 0.95}}
      - {name: pivot4, type: R, status: passive}
      - {name: cable4, type: P, status: active, tension: [0.5, 100.0], length: [0.05, 3.0]}
      - {name: contact4, type: R, status: passive, attachment: [0.2, -0.15]}
