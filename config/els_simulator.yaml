/**/els_simulator:
  ros__parameters:
    rate_hz: 2000.0
    lockstep: false
    lockstep_timeout: 1.0
    voltage_timeout: 0.01
    seed: 0
    fixed_shaft: false
    actuator:
      num:
      - 3400000000.0
      - 20000000000000.0
      - 2.8e+16
      den:
      - 1.0
      - 48000.0
      - 120000000.0
      - 670000000000.0
      - 580000000000000.0
      - 2.4e+16
    plant:
      Km: 37.7
      Ks: 1964.7
      Jm: 0.045
      Bm: 2.16
      voltage_limit: 10.0
      substep: 5.0e-05
      torque_noise_std: 0.0
      torque_range: 300.0
      torque_bits: 16
      encoder_counts: 262144
      disturbance: 0.0
      voltage_delay: 0
    friction:
      Tc: 3.3
      Ts: 4.6
      omega_s: 0.05
      epsilon: 0.01
    realtime:
      priority: 0
      cpus: ''
      lock_memory: false
      gc: manual
