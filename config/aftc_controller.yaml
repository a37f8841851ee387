/**/aftc_controller:
  ros__parameters:
    controller: aftc
    rate_hz: 2000.0
    voltage_limit: 10.0
    autostart: true
    internal_decimation: 1
    trigger: timer
    sensor_timeout: 0.005
    command_timeout: 0.1
    reference_timeout: 0.1
    torque_limit: 250.0
    loss_of_control:
      saturation_time: 0.05
      error_limit: 40.0
      error_time: 0.05
      gap_time: 0.01
    input_conflict: trip
    adapt: true
    reference:
      mode: topic
      gradient: 100.0
    aftc:
      preset: default
      k1: 0.05
      k2: 0.15
      Gamma1: 0.2
      Gamma2: 0.6
      sigma1: 0.15
      sigma2: 0.25
      gamma1: 0.5
      gamma2: 0.5
      rho1: 10.0
      rho2: 8.5
      lambda10: 0.4
      lambda20: 8.0
      phi1: 0.0
      phi2: 0.0
      bound_gains: true
      loop_delay: auto
      gain_margin_db: 10.0
      phase_margin_deg: 30.0
      lambda_max: 10.0
      dead_zone_e1: 0.6
      dead_zone_e2: 0.02
      torque_scale: 300.0
      rate_scale: 3000.0
      w2_scale: 500.0
      e1_scale: 1.0
      e2_scale: 0.1
      feedforward: true
      observer_bandwidth: 300.0
      friction_rate: 20.0
      friction_max: 30.0
      friction_smoothing: 0.05
      fuzzy_friction_rules: 5
      fuzzy_friction_span: 2.5
      fuzzy_friction_spacing: 1.0
      fuzzy_friction_measured: false
      fuzzy_friction_leakage: 0.05
      adapt_rate_Jm: 0.003
      adapt_rate_Bm: 4.0
      adapt_rate_Km: 0.03
      model_bound: 0.6
      model_leakage: 0.02
      velocity_sync: true
      fuzzy_basis: true
      align_samples: 1.5
      reference_lead: true
      reference_cutoff_hz: 1000.0
      inertia_regressor_scale: 300.0
      span_x1: 300.0
      span_e1: 30.0
      span_x2: 10.0
      span_dmu: 2.0
      span_xd: 300.0
      span_w2: 500.0
    pid:
      kp: 0.15
      ki: 10.0
      kd: 0.0002
      derivative_cutoff_hz: 500.0
    fuzzy:
      e_span: 30.0
      de_span: 6000.0
      u_scale: 4.0
      derivative_cutoff_hz: 200.0
    adrc:
      omega_o: 1000.0
      omega_c: 400.0
      b0_scale: 2.0
      loop_delay: 3
      velocity_sync: true
      sync_bandwidth: 300.0
      reference_cutoff_hz: 100.0
    dob:
      q_bandwidth: 210.0
      kp: 0.01
      ki: 0.0
      kd: 2.8e-05
      derivative_cutoff_hz: 500.0
      loop_delay: 4
      velocity_sync: true
      sync_bandwidth: 300.0
      reference_cutoff_hz: 100.0
    model:
      Km: 37.7
      Ks: 1964.7
      Jm: 0.045
      Bm: 2.16
      g1_min: 1964.7
      g2_min: 837.7777777777778
    actuator_model:
      num:
      - 7328.0
      den:
      - 1.0
      - 108.0
      - 7372.0
    realtime:
      priority: 0
      cpus: ''
      lock_memory: false
      gc: manual
