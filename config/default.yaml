# flexcrank's embedded default, what `flexcrank` runs with no arguments:
# the paper's mechanism (Table 1, rod at maximal stiffness) in the coupled
# formulation, driven by the paper's torque law PLUS the torque commands
# received on `torque_command`, against a bearing friction that holds it at
# a steady ~50 rad/s, so that a newcomer sees the paper's motion settle and
# a `ros2 topic pub` has a visible effect. For controller testing use
# config/hil.yaml.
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
      source: law_plus_command  # eq. 13 plus the commands
      mt0: 0.1                  # N m, paper section 3
      mt1: 0.1                  # N m, paper section 3
    mesh:
      n_crank: 1                # "crank is represented by one beam finite element"
      n_rod: 2                  # "... the connecting rod by two finite elements"
    dt: 1.0e-4                  # s; 10 steps a 1-ms tick, 42 per period of the first mode (238 Hz),
                                #   chosen from the work-precision diagram (docs/performance-log.md):
                                #   the largest divisor of 1 ms whose error against Exudyn's converged
                                #   run stays within 0.5 % rms of mid_defl and 1e-3 rad in phi(2 s) on
                                #   a converged mesh (n_rod 8: 0.36 %; 1/7 ms 0.50 %, 1/6 ms 0.70 %);
                                #   on this mesh 0.34 %, phi 6e-5 rad. The paper's 1e-5 s: 0.02 % at n_rod 8
    spectral_radius: 0.8        # generalized-alpha's rho_inf: the crank's 17.5-kHz mode, which a 1e-4-s
                                #   step cannot resolve, decays by 0.8 a step instead of ringing (after a
                                #   torque step Newmark's rho_inf = 1 leaves the crank acceleration 9x its
                                #   signal in error, 0.8 leaves 7 %); the accuracy above is at 0.8
    period_correction: false    # true: the rod's algorithmic mass cancels Newmark's period error (needs
                                #   spectral_radius 1; 0.04 % rms at 2.5e-4 s, docs/engine.md), not for
                                #   stepped commands, whose unresolved modes then ring undamped
    formulation: coupled        # rigid and elastic motion together: the drive feels the rod
    load:
      crank_viscous: 2.0e-3     # N m s/rad at the bearing: the law's mean torque 0.1 N m
                                #   balances it at 50 rad/s, a steady state to watch
      slider_viscous: 0.0       # N s/m
      slider_force: 0.0         # N along +x
    initial:
      angle: 0.0                # rad, "zero initial conditions for crank angle
      speed: 0.0                # rad/s   and crank rotational speed"
    node:
      publish_rate: 1000.0      # Hz, ticks of simulated time (10 solver steps each)
      real_time_factor: 1.0     # 1 real time, 2 twice as fast, 0 as fast as possible
      lockstep: false           # true: one tick per command received
      max_torque: 10.0          # N m, commands beyond are saturated
      command_timeout: 0.5      # s of simulated time without commands -> command torque 0
      max_speed: 1000.0         # rad/s, overspeed trips the simulation
      qos_depth: 10             # reliable keep-last depth of the publishers
      ack_window: 60.0          # s of samples a subscriber may leave unacknowledged before the
                                #   topic stalls for every reader; a crashed one acknowledges
                                #   nothing until its DDS lease ends (Fast DDS 20 s, RustDDS 50 s).
                                #   The node holds ~2.3 kB per tick meanwhile
      publish_clock: true       # rosgraph_msgs/Clock on /clock
      busy_wait_us: 0.0         # wake this early and spin to each deadline (CPU for accuracy)
      tick_phase_us: -1.0       # deadlines this long past each whole period of CLOCK_MONOTONIC; -1: from the start
      publish_tf: true          # /tf of the URDF's joints; false: leave it to robot_state_publisher
      visual_rate: 30.0         # Hz of simulated time, deformed-shape markers
      deflection_scale: 1000.0  # markers magnify the elastic deflections (um -> mm)
      cpu_affinity: []          # CPUs for all the node's threads; empty: any (see config/hil.yaml)
      cpu_dma_latency_us: -1    # PM QoS request while running (0: CPUs poll, never sleep; root); -1: none
      validity: warn            # past 1 % of the rod (the small-strain model's edge): warn and go on;
                                #   trip stops there (config/hil.yaml). Overspeed (max_speed) and the
                                #   rod's yield (rod.yield_strength, default 6061-T6's 276 MPa) always trip
    # rig:                      # the test rig's instruments (docs/hil.md). Absent, as here, every one
    #                           #   is ideal: joint_states carries the model's exact values and the
    #                           #   command acts at once. config/hil.yaml sets a realistic rig, each
    #                           #   number with its source. The keys, at their (ideal) defaults:
    #   seed: 0                 # every noise stream's seed
    #   encoder: {counts_per_rev: 0, offset: 0.0, noise_counts: 0.0, delay_ticks: 0}   # 0 counts: ideal
    #   velocity: ideal         # or difference: the count difference over the tick
    #   velocity_filter_hz: 0.0 # a first-order filter on the velocity; 0: none
    #   actuator: {time_constant: 0.0, torque_limit: 0.0, no_load_speed: 0.0, friction_coulomb: 0.0, friction_viscous: 0.0}
    #                           # s, N m (0: none), rad/s (0: none), N m, N m s/rad
    #   strain_gauge: {enabled: false, excitation: 5.0, gauge_factor: 2.0, gain: 1000.0, bits: 16, range: 10.0, noise: 0.0, drift: 0.0}
    #   faults: []              # e.g. [{at: 0.5, duration: 0.2, channel: encoder, kind: stuck}]
