# Default robustness study (make study): the AFTC presets and the retuned PID over
# inertia × torque-constant mismatch, loop delay and sensor noise (grid), and over
# 16 plants drawn at random (Monte Carlo), extra-torque test, 3 s runs.
# robustness_study config/studies/default.yaml --out results
name: default
controllers:
  - {label: AFTC default, controller: aftc, preset: default}
  - {label: AFTC latency_tolerant, controller: aftc, preset: latency_tolerant}
  - {label: PID retuned, controller: pid, preset: retuned}
scenarios:
  - {name: extra_torque, duration: 3.0}   # s; eF over the last two periods (0.5 s)
plant:
  grid:                       # multipliers of Table 1's values
    Jm: [0.6, 1.0, 1.5]
    Km: [0.8, 1.0, 1.2]
  monte_carlo:
    samples: 16
    factors:
      Jm: {uniform: [0.6, 1.5], seed: 11}
      Bm: {uniform: [0.6, 1.5], seed: 12}
      Km: {normal: [0.95, 0.08], seed: 13}     # a torque constant that drops as the motor heats
      friction: {uniform: [0.5, 2.0], seed: 14}
delay: [0, 1, 2]              # samples between a sample and its voltage
noise: [0.0, 0.2]             # N·m, torque-sensor noise σ
seeds: [0]                    # noise seeds
report:
  heatmaps:
    - {x: Jm, y: Km, metric: removal_pct}
    - {x: delay, y: Jm, metric: eF}
