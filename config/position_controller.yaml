# Position loop: velocity-form PID (Eq 40) + Eq 41 thrust/attitude, tilt limit, feed-forward.
/position_controller:
  ros__parameters:
    use_sim_time: true
    airframe_file: ''
    ts: 0.01                           # [s]
    lockstep: true
    input_timeout: 0.5                 # [s wall]
    kp: [3.0, 3.0, 6.75]               # [1/s^2] per (x, y, z)
    ki: [1.0, 1.0, 3.4]                # [1/s^3]
    kd: [3.0, 3.0, 4.5]                # [1/s]
    accel_limit: [4.0, 4.0, 4.0]       # [m/s^2] bound of the accumulated PID output
    tilt_max_deg: 30.0                 # [deg]
    thrust_min_ratio: 0.3              # [-] of the weight
    thrust_max_ratio: 1.9              # [-] of the weight
    delay_steps: 2                     # pipelining: odom(k) -> attitude_setpoint(k+1) -> ...
    yaw_rate_limit: 1.5                # [rad/s]
    jerk_limit: 10.0                   # [m/s^3] setpoint jerk used for feed-forward
    tilt_rate_ff_limit: 1.0            # [rad/s] roll/pitch-rate feed-forward bound
    # Until the supervisor runs: setpoints from /aela/setpoint or from waypoints below.
    setpoint_source: topic             # topic | waypoints
    waypoints: [0.0, 0.0, 2.0]         # flat list of x, y, z [m, map] triples
    waypoint_segment_s: 5.0            # [s] per segment (minimum-jerk between waypoints)
    yaw_rate: 0.0                      # [rad/s] constant heading rate of the waypoint run
