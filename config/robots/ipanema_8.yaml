# IPAnema-class 8-cable spatial robot (Fraunhofer IPA's IPAnema 1 geometry as published, and as in WireX's
# IPAnema.wcrfx): a 4 m x 3 m x 2 m frame centred on (0, 0, 1) m, exit points at its 8 corners, platform
# points at (+-0.06, +-0.06, 0) m with two cables per platform corner (an upper and a lower one), 8 winches.
# Tension range 7.2 .. 720 N (f_min = 1 % of the IPAnema winch's f_max of 720 N). Point exit points (no
# pulley); the WireX file models 0.1 m pulleys: `rcdpr ... IPAnema.wcrfx` imports that variant.
# The platform mass (10 kg, centre of gravity at the origin) is an assumption of this file.
name: ipanema_8
description: 'IPAnema-class spatial CDPR: 8 cables, fixed exit points at the frame corners.'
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
  - name: pivot1
    type: R
    status: passive
    anchor: [-2.0, 1.5, 2.0]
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
  - name: pivot2
    type: R
    status: passive
    anchor: [2.0, 1.5, 2.0]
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
  - name: pivot3
    type: R
    status: passive
    anchor: [2.0, -1.5, 2.0]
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
  - name: pivot4
    type: R
    status: passive
    anchor: [-2.0, -1.5, 2.0]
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
  - name: pivot5
    type: R
    status: passive
    anchor: [-2.0, 1.5, 0.0]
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
  - name: pivot6
    type: R
    status: passive
    anchor: [2.0, 1.5, 0.0]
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
  - name: pivot7
    type: R
    status: passive
    anchor: [2.0, -1.5, 0.0]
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
  - name: pivot8
    type: R
    status: passive
    anchor: [-2.0, -1.5, 0.0]
  - name: cable8
    type: P
    status: active
    tension: [7.2, 720.0]
    length: [0.05, 6.0]
  - name: contact8
    type: R
    status: passive
    attachment: [-0.06, -0.06, 0.0]
