# The refined, offset, mass-damped mechanism of ked-refined.yaml in the
# coupled formulation: the reference run tests/data/coupled-refined.csv was
# made with it by flexcrank 0.4.1 (`simulate --duration 0.5`), the first
# with the membrane strain's quartic term (it moved this run by 9.0e-6 of
# a coordinate's peak from 87f28aa's, before the coupled solver's rework
# of 2026-12-18, which that rework had kept bit for bit).
flexcrank:
  ros__parameters:
    crank:
      length: 0.1
      area: 1.107e-3
      second_moment: 1.775e-7
      youngs_modulus: 0.71e11
      density: 2710.0
    rod:
      length: 0.4
      area: 1.225e-4
      second_moment: 2.726e-9
      youngs_modulus: 0.71e11
      density: 2710.0
    slider:
      mass: 0.2
      offset: 0.03
    damping:
      alpha: 20.0
      beta: 9.03e-7
    torque:
      source: law
      mt0: 0.1
      mt1: 0.1
    mesh:
      n_crank: 2
      n_rod: 8
    dt: 1.0e-5
    formulation: coupled

    initial:
      angle: 0.0
      speed: 0.0
