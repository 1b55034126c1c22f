# EKF node (paper Sec 4.4; design, Q and R choices: docs/estimation.md).
# R: the sensor noise sigmas of the simulator's sensor suite (core/sensors.py defaults).
# Q: tuned on 60 s noisy hover and manoeuvre flights of the simulator core
#    (test/core/test_ekf.py): smallest values that keep the NEES inside its 95 % band.
/ekf:
  ros__parameters:
    use_sim_time: true
    airframe_file: ''                 # '' = the package's config/airframe.yaml (nominal)
    lockstep: true                    # compute when imu+position+velocity+speeds of k are in
    input_timeout: 0.5                # [s wall] then compute stale with the newest inputs
    period: 0.01                      # [s] nominal sensor step Ts
    max_dt: 0.1                       # [s] longer gaps are predicted across but counted
    # R (measurement noise sigmas)
    gyro_std: 0.003                   # [rad/s]
    attitude_std: 0.005               # [rad] AHRS roll, pitch
    yaw_std: 0.005                    # [rad] AHRS yaw
    altimeter_std: 0.01               # [m]
    position_std: 0.02                # [m] GNSS x, y
    velocity_std: 0.02                # [m/s] GNSS vx, vy
    vertical_velocity_std: 0.02       # [m/s] GNSS vz
    # Q (process noise)
    angular_accel_std: 0.005          # [rad/s^2] white, on the rate rows
    disturbance_walk_std: 0.02        # [rad/s^2/sqrt(s)] random walk of d_p, d_q, d_r
    vertical_accel_std: 0.05          # [m/s^2] white, on z_dot
    vertical_disturbance_walk_std: 0.2  # [m/s^2/sqrt(s)] random walk of d_z
    horizontal_accel_std: 0.1         # [m/s^2] white, on vx, vy
    horizontal_bias_walk_std: 0.1     # [m/s^2/sqrt(s)] random walk of bx, by
    # Torque-onset gate (a fault's rate jump passes within one sample)
    onset_gate_sigma: 4.5             # [-] gyro innovation / its sigma
    onset_accel_std: 100.0            # [rad/s^2] onset variance added to d then
    # Initial covariance (sigmas)
    initial_angle_std: 0.05           # [rad]
    initial_rate_std: 0.05            # [rad/s]
    initial_position_std: 0.5         # [m]
    initial_velocity_std: 0.2         # [m/s]
    initial_disturbance_std: 0.5      # [rad/s^2]
    max_blind_steps: 10               # steps without gyro before the output is invalid
