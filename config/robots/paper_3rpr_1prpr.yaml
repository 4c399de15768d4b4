# Reference robot of Raman, Schmid & Krovi, section 4: Case 4, 3-RPR + 1-PRPR (only chain 1 slider active).
# Frame 1 m x 1 m centred on the origin; platform 0.39 m x 0.16 m; cable tension 0..1 N;
# slider force -0.1..0.1 N. Chain i runs from frame corner A_i to platform corner B_i in the
# same quadrant (uncrossed). Chains 1-2 ride the top edge (y = 0.5), chains 3-4 the bottom
# edge (y = -0.5); each slider's home is its corner and its rail spans the whole edge.
# Masses are not given by the paper (it neglects dynamics); the values below only serve the sim.
name: paper_3rpr_1prpr
description: >-
  Single mobile base: chain 1 slider actuated, sliders 2-4 braked.
frame: {width: 1.0, height: 1.0}
platform: {width: 0.39, height: 0.16, mass: 0.1, linear_damping: 0.5, angular_damping: 0.01}
gravity: [0.0, 0.0]
chains:
  - name: chain1
    joints:
      - {name: slider1, type: P, status: active, force: [-0.1, 0.1], mass: 0.05, damping: 0.2,
         rail: {origin: [0.0, 0.5], direction: [1.0, 0.0], travel: [-0.5, 0.5], home: 0.5}}
      - {name: pivot1, type: R, status: passive}
      - {name: cable1, type: P, status: active, tension: [0.0, 1.0], length: [0.01, 1.5]}
      - {name: contact1, type: R, status: passive, attachment: [0.195, 0.08]}
  - name: chain2
    joints:
      - {name: slider2, type: P, status: locked, force: [-0.1, 0.1], mass: 0.05, damping: 0.2,
         rail: {origin: [0.0, 0.5], direction: [1.0, 0.0], travel: [-0.5, 0.5], home: -0.5}}
      - {name: pivot2, type: R, status: passive}
      - {name: cable2, type: P, status: active, tension: [0.0, 1.0], length: [0.01, 1.5]}
      - {name: contact2, type: R, status: passive, attachment: [-0.195, 0.08]}
  - name: chain3
    joints:
      - {name: slider3, type: P, status: locked, force: [-0.1, 0.1], mass: 0.05, damping: 0.2,
         rail: {origin: [0.0, -0.5], direction: [1.0, 0.0], travel: [-0.5, 0.5], home: -0.5}}
      - {name: pivot3, type: R, status: passive}
      - {name: cable3, type: P, status: active, tension: [0.0, 1.0], length: [0.01, 1.5]}
      - {name: contact3, type: R, status: passive, attachment: [-0.195, -0.08]}
  - name: chain4
    joints:
      - {name: slider4, type: P, status: locked, force: [-0.1, 0.1], mass: 0.05, damping: 0.2,
         rail: {origin: [0.0, -0.5], direction: [1.0, 0.0], travel: [-0.5, 0.5], home: 0.5}}
      - {name: pivot4, type: R, status: passive}
      - {name: cable4, type: P, status: active, tension: [0.0, 1.0], length: [0.01, 1.5]}
      - {name: contact4, type: R, status: passive, attachment: [0.195, -0.08]}
