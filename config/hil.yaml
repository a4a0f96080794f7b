# Hardware-in-the-loop set-up for controller testing: the paper's mechanism
# (rod at maximal stiffness) in the coupled formulation (the crank angle a
# controller reads feels the flexible rod), driven by the torque commands
# alone. With no
# command for node.command_timeout the command torque falls to 0 (watchdog).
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
      yield_strength: 276.0e6   # Pa, aluminium 6061-T6 (ASM data sheet; the paper names no alloy):
                                #   a tick whose outer-fibre strain reaches 276 MPa / E = 3890 ue
                                #   trips "the rod would yield"
    slider:
      mass: 0.2                 # kg, "at point 4 there is attached mass m = 0.2 kg"
      offset: 0.0               # m, the paper's slider runs through the crank pivot
    damping:
      alpha: 0.0                # 1/s, eq. 7 uses stiffness-proportional damping only
      beta: 9.03e-7             # s, paper section 3
    torque:
      source: command           # torque_command only; mt0/mt1 unused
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
    initial:
      angle: 0.0                # rad, "zero initial conditions for crank angle
      speed: 0.0                # rad/s   and crank rotational speed"
    node:
      publish_rate: 1000.0      # Hz
      real_time_factor: 1.0
      lockstep: false
      max_torque: 2.0           # N m, 20x the paper's mean torque
      command_timeout: 0.1      # s, 100 missed 1 kHz commands
      max_speed: 500.0          # rad/s
      qos_depth: 10             # keep-last depth of the publishers; qos_overrides (docs/ros.md) sets a topic's own, or best effort
      publish_clock: false      # real hardware sends no /clock; the controller runs on wall time. And
                                #   ros2-client's spinner subscribes /clock itself, so each sample would
                                #   wake the node's own tokio thread (~5 % of a core at 1 kHz here).
                                #   true for use_sim_time consumers (docs/ros2_control.md, Timing)
      busy_wait_us: 0.0         # see config/default.yaml
      tick_phase_us: -1.0       # several rigs on one CPU: give each its own phase (k x period / N) so their
                                #   ticks interleave instead of colliding (docs/realtime.md)
      publish_tf: true          # /tf of the URDF's joints; false: leave it to robot_state_publisher
      visual_rate: 30.0         # Hz of simulated time, deformed-shape markers
      deflection_scale: 1000.0  # markers magnify the elastic deflections (um -> mm)
      cpu_affinity: [1]         # all the node's threads on CPU 1 (ros2_control's cpu_affinity);
                                #   keep the controller on the other CPUs
      cpu_dma_latency_us: -1    # 0 on a machine given to the test (root): the CPUs poll instead of
                                #   sleeping, and wake-ups come on time (docs/realtime.md)
      validity: trip            # stop at the step where the rod's midspan deflection passes 1 % of
                                #   the rod (4 mm), the edge of the small-strain model: a plant that
                                #   has left its model must not pretend (warn: log it and go on)
    rig:                        # the test rig's instruments (docs/hil.md): what the controller reads
                                #   on joint_states and strain_gauge, and what acts on the crank.
                                #   mechanism_state, /tf and the markers stay the model's exact values
      seed: 1                   # every noise stream's seed (one stream per channel; logged, in bags)
      encoder:                  # an industrial incremental encoder on the crank shaft
        counts_per_rev: 10000   # 2500 lines, 4x quadrature: the common servo-motor encoder
        offset: 0.0             # rad, the index at the model's phi = 0
        noise_counts: 0.1       # edge jitter, a tenth of a count (no data-sheet figure: a rough one)
        delay_ticks: 1          # the drive's position of the previous cycle (a fieldbus's latency)
      velocity: difference      # (count_k - count_k-1) / T, as a drive estimates it: 0.63 rad/s per count
      velocity_filter_hz: 50.0  # the drive's first-order velocity filter; at 200 Hz the rod's 238-Hz mode, which the
                                #   coupled crank speed carries, passes it, and a PI on it goes unstable (docs/hil.md)
      actuator:                 # a small brushless servo and its drive
        time_constant: 0.0005   # s, a current loop of 320 Hz bandwidth (the slow end of servo drives)
        torque_limit: 2.0       # N m, the drive's peak current, = node.max_torque
        no_load_speed: 480.0    # rad/s, 48 V over a back-EMF constant of 0.1 V s/rad (4600 rpm)
        friction_coulomb: 0.01  # N m, bearings and shaft seal, ~1 % of the peak torque
        friction_viscous: 2.0e-5  # N m s/rad
      strain_gauge:             # a 120-ohm foil gauge on the rod's outer fibre at midspan
        enabled: true
        excitation: 5.0         # V, quarter bridge
        gauge_factor: 2.0       # constantan foil
        gain: 1000.0            # bridge amplifier
        bits: 16                # ADC over +-range: 0.12 microstrain per count
        range: 10.0             # V: +-4000 microstrain, just beyond the rod's yield (3890)
        noise: 0.001            # V at the ADC (1 uV at the bridge: 0.4 microstrain)
        drift: 0.0              # V/s; a bridge amplifier's ~1 uV/K at the input: none at a steady temperature
