# Parameters of the `sim` node (quadftc_ros/nodes/sim_params.py describes each one; units in
# the key names' descriptions: `ros2 param describe /sim NAME`). Live: paused,
# end_time, motor_loss, step_timeout, republish_period, status_period, wind_speed,
# wind_direction_deg, turbulence; mode and
# output_rate_hz are read-only; the rest apply at /sim/reset (docs/parameters.md).
/sim:
  ros__parameters:
    use_sim_time: false          # the sim IS the clock source
    mode: lockstep               # lockstep | realtime
    paused: false
    end_time: 0.0                # [s since reset] last step of the episode, then held; 0 = none
    initial_position: [0.0, 0.0, 0.0]   # [m, map]; on the ground by default
    initial_yaw: 0.0             # [rad]
    motor_loss: [0.0, 0.0, 0.0, 0.0]
    # Scenario fault schedule, parallel arrays; a time < 0 is an unused placeholder.
    fault_times: [-1.0]          # [s since reset]
    fault_motors: [0]            # 1..4
    fault_losses: [0.0]          # [0, 1]
    seed: 1
    physics_rate_hz: 1000.0      # RK4 substeps [Hz]
    output_rate_hz: 100.0        # Ts = 0.01 s
    step_timeout: 0.5            # [wall s] lockstep wait before stepping with the last command
    republish_period: 0.1        # [wall s] lockstep republish of the current step
    status_period: 0.1           # [sim s] /sim/status
    airframe_file: ''            # '' = config/airframe.yaml (truth section)
    world: open_field            # config/worlds/NAME.yaml or a path
    noise_enabled: true
    gyro_noise_std: 0.003        # [rad/s]
    gyro_bias: [0.0, 0.0, 0.0]   # [rad/s]
    accel_noise_std: 0.05        # [m/s^2]
    accel_bias: [0.0, 0.0, 0.0]  # [m/s^2]
    attitude_noise_std: 0.005    # [rad]
    position_noise_std: 0.02     # [m]
    position_bias: [0.0, 0.0, 0.0]  # [m]
    altitude_noise_std: 0.01     # [m]
    velocity_noise_std: 0.02     # [m/s]
    camera_period: 0.2           # [sim s], 5 Hz; 0 = off
    camera_width: 160            # [px]
    camera_height: 120           # [px]
    camera_fov_deg: 90.0         # [deg] horizontal
    camera_noise_std: 4.0        # [grey levels]
    # Wind (core/wind.py, docs/simulator.md "Wind"). Live: wind_speed, wind_direction_deg,
    # turbulence; the rest at /sim/reset. All off: the still-air simulator, to the bit.
    wind_speed: 0.0              # [m/s] mean wind
    wind_direction_deg: 0.0      # [deg] where it blows from, clockwise from north (map +y)
    turbulence: none             # none | light | moderate | severe (MIL-HDBK-1797 Dryden)
    turbulence_speed_min: 2.0    # [m/s] floor of the frozen-turbulence transport speed
    rotor_inflow: 0.0            # [N/((rad/s)(m/s))] k_v; 5.29e-4 = the S500 estimate
    gust_times: [-1.0]           # [s since reset] 1-cosine gusts; < 0 = unused placeholder
    gust_amplitudes: [0.0]       # [m/s] peak
    gust_durations: [1.0]        # [s] rise and fall
    gust_directions_deg: [0.0]   # [deg] where each blows from
    battery_enabled: false       # core/battery.py: 4S pack whose sag caps the rotor speed
    battery_capacity_ah: 5.0     # [A h]
    battery_initial_soc: 1.0     # [-]
