rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  relative_file_paths:
  - loading_test_extra_torque_20261217_040531_0.mcap
  - loading_test_extra_torque_20261217_040531_1.mcap
  - loading_test_extra_torque_20261217_040531_2.mcap
  - loading_test_extra_torque_20261217_040531_3.mcap
  - loading_test_extra_torque_20261217_040531_4.mcap
  - loading_test_extra_torque_20261217_040531_5.mcap
  - loading_test_extra_torque_20261217_040531_6.mcap
  duration:
    nanoseconds: 5379524290
  starting_time:
    nanoseconds_since_epoch: 1797480334108060846
  message_count: 19556
  topics_with_message_count:
  - topic_metadata:
      name: /loading_test/metadata
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 1
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
    message_count: 1
  - topic_metadata:
      name: /els/joint_states
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
    message_count: 4273
  - topic_metadata:
      name: /actuator/command
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64
      type_description_hash: RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
    message_count: 199
  - topic_metadata:
      name: /load/torque_reference
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64
      type_description_hash: RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
    message_count: 199
  - topic_metadata:
      name: /els/motor_voltage
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64
      type_description_hash: RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
    message_count: 5294
  - topic_metadata:
      name: /actuator/joint_states
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
    message_count: 4273
  - topic_metadata:
      name: /aftc/internal
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
    message_count: 5293
  - topic_metadata:
      name: /diagnostics
      offered_qos_profiles: []
      serialization_format: cdr
      type: diagnostic_msgs/msg/DiagnosticArray
      type_description_hash: RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
    message_count: 24
  compression_format: ''
  compression_mode: ''
  files:
  - duration:
      nanoseconds: 552649581
    message_count: 3167
    path: loading_test_extra_torque_20261217_040531_0.mcap
    starting_time:
      nanoseconds_since_epoch: 1797480334108060846
  - duration:
      nanoseconds: 1105748965
    message_count: 3781
    path: loading_test_extra_torque_20261217_040531_1.mcap
    starting_time:
      nanoseconds_since_epoch: 1797480334660863855
  - duration:
      nanoseconds: 956233976
    message_count: 3641
    path: loading_test_extra_torque_20261217_040531_2.mcap
    starting_time:
      nanoseconds_since_epoch: 1797480335768101202
  - duration:
      nanoseconds: 786174156
    message_count: 2701
    path: loading_test_extra_torque_20261217_040531_3.mcap
    starting_time:
      nanoseconds_since_epoch: 1797480336730344692
  - duration:
      nanoseconds: 881696619
    message_count: 3216
    path: loading_test_extra_torque_20261217_040531_4.mcap
    starting_time:
      nanoseconds_since_epoch: 1797480337517097183
  - duration:
      nanoseconds: 802044017
    message_count: 2472
    path: loading_test_extra_torque_20261217_040531_5.mcap
    starting_time:
      nanoseconds_since_epoch: 1797480338398892036
  - duration:
      nanoseconds: 273450023
    message_count: 578
    path: loading_test_extra_torque_20261217_040531_6.mcap
    starting_time:
      nanoseconds_since_epoch: 1797480339214135113
  custom_data:
    ptss_aftc.package: ptss_aftc
    ptss_aftc.package_version: 0.1.0
    ptss_aftc.scenario: '{"name": "extra_torque", "description": "extra-torque elimination,
      \u03b8d = 0.1 sin(8\u03c0 t) rad, xd = 0 (Fig. 7, Table 2)", "duration": 3.0,
      "period": 0.25, "fixed_shaft": false, "gradient": null, "frequency": 4.0}'
    ptss_aftc.controller_parameters: '{"actuator_model.den": [1.0, 108.0, 7372.0],
      "actuator_model.num": [7328.0], "adapt": true, "aftc.Gamma1": 0.2, "aftc.Gamma2":
      0.6, "aftc.adapt_rate_Bm": 4.0, "aftc.adapt_rate_Jm": 0.003, "aftc.adapt_rate_Km":
      0.03, "aftc.align_samples": 1.5, "aftc.bound_gains": true, "aftc.dead_zone_e1":
      0.6, "aftc.dead_zone_e2": 0.02, "aftc.e1_scale": 1.0, "aftc.e2_scale": 0.1,
      "aftc.feedforward": true, "aftc.friction_max": 10.0, "aftc.friction_rate": 20.0,
      "aftc.friction_smoothing": 0.05, "aftc.fuzzy_basis": true, "aftc.gain_margin_db":
      10.0, "aftc.gamma1": 0.5, "aftc.gamma2": 0.5, "aftc.k1": 0.05, "aftc.k2": 0.15,
      "aftc.lambda10": 0.4, "aftc.lambda20": 8.0, "aftc.lambda_max": 10.0, "aftc.loop_delay":
      6, "aftc.model_bound": 0.6, "aftc.model_leakage": 0.02, "aftc.observer_bandwidth":
      300.0, "aftc.phase_margin_deg": 30.0, "aftc.phi1": 0.0, "aftc.phi2": 0.0, "aftc.preset":
      "latency_tolerant", "aftc.rate_scale": 3000.0, "aftc.reference_lead": true,
      "aftc.rho1": 10.0, "aftc.rho2": 8.5, "aftc.sigma1": 0.15, "aftc.sigma2": 0.25,
      "aftc.span_dmu": 2.0, "aftc.span_e1": 30.0, "aftc.span_w2": 500.0, "aftc.span_x1":
      300.0, "aftc.span_x2": 10.0, "aftc.span_xd": 300.0, "aftc.torque_scale": 300.0,
      "aftc.velocity_sync": true, "aftc.w2_scale": 500.0, "autostart": true, "command_timeout":
      0.1, "controller": "aftc", "fuzzy.de_span": 6000.0, "fuzzy.derivative_cutoff_hz":
      200.0, "fuzzy.e_span": 30.0, "fuzzy.u_scale": 4.0, "internal_decimation": 1,
      "loss_of_control.error_limit": 40.0, "loss_of_control.error_time": 0.05, "loss_of_control.gap_time":
      0.01, "loss_of_control.saturation_time": 0.05, "model.Bm": 2.16, "model.Jm":
      0.045, "model.Km": 37.7, "model.Ks": 1964.7, "model.g1_min": 1964.7, "model.g2_min":
      837.7777777777778, "pid.derivative_cutoff_hz": 500.0, "pid.kd": 0.0002, "pid.ki":
      10.0, "pid.kp": 0.15, "rate_hz": 2000.0, "realtime.cpus": "", "realtime.gc":
      "manual", "realtime.lock_memory": false, "realtime.priority": 0, "reference.gradient":
      100.0, "reference.mode": "topic", "reference_timeout": 0.1, "sensor_timeout":
      0.05, "start_type_description_service": true, "torque_limit": 250.0, "trigger":
      "timer", "use_sim_time": false, "voltage_limit": 10.0}'
    ptss_aftc.saturation: '{"voltage_limit": 10.0, "fraction": 0.999, "ticks": 5294,
      "saturated_ticks": 0, "longest_ticks": 0, "longest_s": 0.0, "max_saturation_s":
      0.05}'
    ptss_aftc.test_window: '{"start_ns": 1797480334627965530, "end_ns": 1797480337627965530,
      "clock": "wall", "description": "node-clock time (ns, the els/joint_states header-stamp
      base) of the first set-point and of the scenario end; metrics end at end_ns"}'
    ptss_aftc.validity: '{"valid": false, "reasons": ["controller tripped by command_timeout:
      actuator/command 0.102689 s old > command_timeout 0.1 s (diagnostics at 1797480334.977
      s)", "the controller tripped 1 time(s) during the test"], "warnings": ["199
      set-points published of 6800 at rate_hz 2000 (3 %): the driver was starved,
      the result is degraded", "4273 els/joint_states samples recorded of about 6800
      (63 %): the loop was starved, the result is degraded"]}'
  ros_distro: rosbags
