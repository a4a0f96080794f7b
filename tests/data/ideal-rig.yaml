# Every instrument of the rig ideal (the rig's defaults), for the tests of
# the node's own plumbing on config/hil.yaml: --params-file after it.
flexcrank:
  ros__parameters:
    rig:
      encoder: {counts_per_rev: 0, offset: 0.0, noise_counts: 0.0, delay_ticks: 0}
      velocity: ideal
      velocity_filter_hz: 0.0
      actuator: {time_constant: 0.0, torque_limit: 0.0, no_load_speed: 0.0, friction_coulomb: 0.0, friction_viscous: 0.0}
      strain_gauge: {enabled: false}
      faults: []
