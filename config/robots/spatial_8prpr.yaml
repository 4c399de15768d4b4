# Reconfigurable spatial r-CDPR, the spatial counterpart of the paper's 4-PRPR: the IPAnema-class frame
# (4 m x 3 m x 2 m) and platform of ipanema_8, but each of the 8 exit points rides an active slider on a
# vertical rail on one of the four frame pillars: on each pillar the upper slider travels z = 1..2 m and the
# lower one z = 0..1 m (they cannot cross). Home = the IPAnema corners (z = 2 and z = 0).
# Slider force -400..400 N, carriage 2 kg; tensions 7.2..720 N. Masses and damping are assumptions.
name: spatial_8prpr
description: 'Reconfigurable spatial CDPR: 8 cables whose exit points ride active sliders on the 4 frame pillars.'
dof: 6
frame:
  size: [4.0, 3.0, 2.0]
  center: [0.0, 0.0, 1.0]
platform:
  mass: 10.0
  center_of_gravity: [0.0, 0.0, 0.0]
  size: [0.12, 0.12, 0.05]
  inertia: [0.05, 0.05, 0.08]
  linear_damping: 5.0
  angular_damping: 0.5
gravity: [0.0, 0.0, -9.81]
chains:
- name: chain1
  joints:
  - name: slider1
    type: P
    status: active
    force: [-400.0, 400.0]
    mass: 2.0
    damping: 20.0
    rail:
      origin: [-2.0, 1.5, 0.0]
      direction: [0.0, 0.0, 1.0]
      travel: [1.0, 2.0]
      home: 2.0
  - name: pivot1
    type: R
    status: passive
  - name: cable1
    type: P
    status: active
    tension: [7.2, 720.0]
    length: [0.05, 6.0]
  - name: contact1
    type: R
    status: passive
    attachment: [-0.06, 0.06, 0.0]
- name: chain2
  joints:
  - name: slider2
    type: P
    status: active
    force: [-400.0, 400.0]
    mass: 2.0
    damping: 20.0
    rail:
      origin: [2.0, 1.5, 0.0]
      direction: [0.0, 0.0, 1.0]
      travel: [1.0, 2.0]
      home: 2.0
  - name: pivot2
    type: R
    status: passive
  - name: cable2
    type: P
    status: active
    tension: [7.2, 720.0]
    length: [0.05, 6.0]
  - name: contact2
    type: R
    status: passive
    attachment: [0.06, 0.06, 0.0]
- name: chain3
  joints:
  - name: slider3
    type: P
    status: active
    force: [-400.0, 400.0]
    mass: 2.0
    damping: 20.0
    rail:
      origin: [2.0, -1.5, 0.0]
      direction: [0.0, 0.0, 1.0]
      travel: [1.0, 2.0]
      home: 2.0
  - name: pivot3
    type: R
    status: passive
  - name: cable3
    type: P
    status: active
    tension: [7.2, 720.0]
    length: [0.05, 6.0]
  - name: contact3
    type: R
    status: passive
    attachment: [0.06, -0.06, 0.0]
- name: chain4
  joints:
  - name: slider4
    type: P
    status: active
    force: [-400.0, 400.0]
    mass: 2.0
    damping: 20.0
    rail:
      origin: [-2.0, -1.5, 0.0]
      direction: [0.0, 0.0, 1.0]
      travel: [1.0, 2.0]
      home: 2.0
  - name: pivot4
    type: R
    status: passive
  - name: cable4
    type: P
    status: active
    tension: [7.2, 720.0]
    length: [0.05, 6.0]
  - name: contact4
    type: R
    status: passive
    attachment: [-0.06, -0.06, 0.0]
- name: chain5
  joints:
  - name: slider5
    type: P
    status: active
    force: [-400.0, 400.0]
    mass: 2.0
    damping: 20.0
    rail:
      origin: [-2.0, 1.5, 0.0]
      direction: [0.0, 0.0, 1.0]
      travel: [0.0, 1.0]
      home: 0.0
  - name: pivot5
    type: R
    status: passive
  - name: cable5
    type: P
    status: active
    tension: [7.2, 720.0]
    length: [0.05, 6.0]
  - name: contact5
    type: R
    status: passive
    attachment: [-0.06, 0.06, 0.0]
- name: chain6
  joints:
  - name: slider6
    type: P
    status: active
    force: [-400.0, 400.0]
    mass: 2.0
    damping: 20.0
    rail:
      origin: [2.0, 1.5, 0.0]
      direction: [0.0, 0.0, 1.0]
      travel: [0.0, 1.0]
      home: 0.0
  - name: pivot6
    type: R
    status: passive
  - name: cable6
    type: P
    status: active
    tension: [7.2, 720.0]
    length: [0.05, 6.0]
  - name: contact6
    type: R
    status: passive
    attachment: [0.06, 0.06, 0.0]
- name: chain7
  joints:
  - name: slider7
    type: P
    status: active
    force: [-400.0, 400.0]
    mass: 2.0
    damping: 20.0
    rail:
      origin: [2.0, -1.5, 0.0]
      direction: [0.0, 0.0, 1.0]
      travel: [0.0, 1.0]
      home: 0.0
  - name: pivot7
    type: R
    status: passive
  - name: cable7
    type: P
    status: active
    tension: [7.2, 720.0]
    length: [0.05, 6.0]
  - name: contact7
    type: R
    status: passive
    attachment: [0.06, -0.06, 0.0]
- name: chain8
  joints:
  - name: slider8
    type: P
    status: active
    force: [-400.0, 400.0]
    mass: 2.0
    damping: 20.0
    rail:
      origin: [-2.0, -1.5, 0.0]
      direction: [0.0, 0.0, 1.0]
      travel: [0.0, 1.0]
      home: 0.0
  - name: pivot8
    type: R
    status: passive
  - name: cable8
    type: P
    status: active
    tension: [7.2, 720.0]
    length: [0.05, 6.0]
  - name: contact8
    type: R
    status: passive
    attachment: [-0.06, -0.06, 0.0]
