# The control-integrity evidence: the AFTC default preset at 0-6 samples of loop
# delay with 0.2 N·m (σ) torque-sensor noise, 120 s runs, on the nominal plant
# (the runs behind `python -m ptss_sim.closed_loop.studies evidence`; the preset's loop_delay
# auto is designed for each run's delay, as a measurement of that loop would find it).
# robustness_study config/studies/control_integrity.yaml --out results/integrity
name: control integrity (AFTC default, delay 0-6, 0.2 N·m noise)
controllers:
  - {label: AFTC default, controller: aftc, preset: default}
scenarios:
  - {name: extra_torque, duration: 120.0}
  - {name: static_6hz, duration: 120.0}
delay: [0, 1, 2, 3, 4, 5, 6]
noise: [0.2]
seeds: [0]
report:
  heatmaps:
    - {x: delay, y: noise, metric: eF}
