# Attitude loop: desired first-order Euler dynamics (Fig. 6) -> body-rate setpoint.
/attitude_controller:
  ros__parameters:
    use_sim_time: true
    airframe_file: ''
    ts: 0.01                           # [s]
    lockstep: true
    input_timeout: 0.5                 # [s wall]
    gain: [6.0, 6.0, 2.5]              # [1/s] per (roll, pitch, yaw)
    rate_limit: [3.5, 3.5, 1.5]        # [rad/s] per (p, q, r)
    delay_steps: 1                     # pipelining: odom(k) -> rate_setpoint(k+1)
    feedforward: true
