# The slider-crank of Hać, "Influence of machining accuracy of links on
# dynamic response of planar mechanisms": connecting rod at the MAXIMAL
# stiffness its ISO 286 tolerances admit (Ø16 h11 outside, Ø10 H12 inside:
# both at nominal, wall 3.00 mm). Values verbatim from the paper's Table 1.
# ROS 2 parameter-file layout: the same file serves `flexcrank simulate
# --config` and `flexcrank node --ros-args --params-file`.
flexcrank:
  ros__parameters:
    crank:                      # nominal section (Table 1, "Crank")
      length: 0.1               # m
      area: 1.107e-3            # m^2
      second_moment: 1.775e-7   # m^4
      youngs_modulus: 0.71e11   # Pa (aluminium)
      density: 2710.0           # kg/m^3
    rod:                        # Table 1, "Connecting Rod", maximal value
      length: 0.4               # m
      area: 1.225e-4            # m^2
      second_moment: 2.726e-9   # m^4
      youngs_modulus: 0.71e11   # Pa
      density: 2710.0           # kg/m^3
    slider:
      mass: 0.2                 # kg, "at point 4 there is attached mass m = 0.2 kg"
      offset: 0.0               # m, the paper's slider runs through the crank pivot
    damping:
      alpha: 0.0                # 1/s, eq. 7 uses stiffness-proportional damping only
      beta: 9.03e-7             # s, paper section 3
    torque:
      source: law               # M_t = mt0 + mt1 sin(phi), eq. 13
      mt0: 0.1                  # N m, paper section 3
      mt1: 0.1                  # N m, paper section 3
    mesh:
      n_crank: 1                # "crank is represented by one beam finite element"
      n_rod: 2                  # "... the connecting rod by two finite elements"
    dt: 1.0e-5                  # s; 420 steps per period of the first mode (238 Hz); the implicit
                                #   integrator stays stable for the 34 kHz axial mode (omega*dt = 2.1)
    formulation: ked            # the paper's one-way (kineto-elastodynamic) model
    initial:
      angle: 0.0                # rad, "zero initial conditions for crank angle
      speed: 0.0                # rad/s   and crank rotational speed"
