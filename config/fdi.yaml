# FDI node (paper Sec 4.5, Eqs 48-49; design and calibration: docs/fdi.md).
# The measured one-sample jumps are in config/fdi_table.yaml (quadftc calibrate-fdi).
/fdi:
  ros__parameters:
    use_sim_time: true
    airframe_file: ''                 # '' = the package's config/airframe.yaml (nominal)
    lockstep: true                    # compute when odom(k) + wrench(k-1) are in
    input_timeout: 0.5                # [s wall] then compute stale with the newest inputs
    ts: 0.01                          # [s] nominal step Ts (= sim output step)
    odom_topic: /ekf/odom             # state estimate input
    # Thresholds on the model-based residual (the paper's 2 deg/s: above the noise, below
    # the 10 % jump of 2.55 deg/s; a 5 % loss, 1.3 deg/s, stays undetected).
    p_threshold_dps: 2.0              # [deg/s per sample]
    q_threshold_dps: 2.0              # [deg/s per sample]
    command_change_gain: 0.1          # [-] threshold widening per commanded rate change
    magnitude_samples: 2              # samples for Eqs 48-49 (largest kept, before reconfig)
    min_thrust: 0.5                   # [N] floor of T_i in Eqs 48-49
    settle_samples: 20                # samples after a reset before detection is armed
    speed_noise_std: 0.0              # [rad/s] realtime: /sim/motor_speeds noise sigma (sim: 0)
    diagnostics_period: 1.0           # [s sim] /diagnostics republish period
