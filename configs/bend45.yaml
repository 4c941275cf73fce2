# 45-degree cantilever bend under a dead out-of-plane tip load (Bathe & Bolourchi 1979, Int. J. Numer.
# Meth. Eng. 14, 961-986; Simo & Vu-Quoc 1986, Comput. Meth. Appl. Mech. Eng. 58, 79-116).
# Arc of radius 100 m in the horizontal (x-y) plane, 45 deg, clamped at the root, tangent along +x at the
# root and curving towards +y; square section with E = 1e7, G = E/2, A = 1, I = 1/12, J = 0.141.
# Published tip position at P = 600: (47.2, 15.9, 53.4) (Bathe & Bolourchi), (47.23, 15.79, 53.37)
# (Simo & Vu-Quoc), i.e. a tip displacement of about (-23.5, -13.4, 53.4) from (70.71, 29.29, 0).
name: bend45
description: 45-deg bend, R = 100, 15 elements, dead tip load 600 along z, 10 load steps, all modes.
structure:
  root: {name: root, position: [0.0, 0.0, 0.0]}
  boundary: {kind: clamped, node: root}
  sections:
    square:
      # unit density: mass and inertias only set the modal basis (all modes kept: the static answer
      # does not depend on them)
      mass_per_length: 1.0
      inertia_per_length: [0.16666666666666666, 0.08333333333333333, 0.08333333333333333]
      EA: 1.0e7
      GA2: 5.0e6
      GA3: 5.0e6
      GJ: 7.05e5
      EI2: 8.333333333333334e5
      EI3: 8.333333333333334e5
  segments:
    - name: bend
      start: root
      direction: [1.0, 0.0, 0.0]
      arc: {radius: 100.0, angle_deg: 45.0, axis: [0.0, 0.0, 1.0]}
      n_elements: 15
      section: square
      end_name: tip
loads:
  - node: tip
    kind: dead
    force_N: [0.0, 0.0, 600.0]
    moment_Nm: [0.0, 0.0, 0.0]
flight:
  gravity: 0.0
static:
  load_steps: 10
modes:
  n_modes: 10000   # capped to all modes (90 for 15 clamped elements)
