# Inner (body-rate) loop + mixer: adaptive NDI (paper Eqs 16-17, 25-36) or the PID baseline
# (Fig. 11). Gains are per axis [roll, pitch, yaw]. Derivation and choices: docs/control.md.
/rate_controller:
  ros__parameters:
    use_sim_time: true
    airframe_file: ''                  # '' = the package's config/airframe.yaml (nominal)
    rate_controller: adaptive_ndi      # adaptive_ndi | pid
    use_fdi: true                      # false: no fdi node in the graph (healthy mixing)
    ts: 0.01                           # [s] loop period = sim output step
    lockstep: true                     # compute when odom(k)+rate_sp(k)+fdi(k-1) are in
    input_timeout: 0.5                 # [s wall] then compute stale with the newest inputs
    # Adaptive NDI: reference model per axis and its tau_m [s] (second_order: double pole,
    # follows a ramping rate command without lag but rings behind the rotor lag on jerky
    # commands: docs/control.md, Gain choice), C2 poles [-] (1/C2 SPR, Eq 39), k_m [-].
    ndi_reference_model: [first_order, first_order, first_order]
    ndi_reference_time_constant: [0.1, 0.1, 0.15]
    ndi_c2_poles: [0.86, 0.3]
    ndi_k_m: 0.0
    ndi_delta_filter: 0.3              # 1 = the paper's raw last-sample Delta estimate
    ndi_delta_limit: 2.0               # [rad/s per step] bound on |Delta_hat|
    # PID baseline (accelerations: torque = I * (...)).
    pid_kp: [12.0, 12.0, 6.0]          # [1/s]
    pid_ki: [20.0, 20.0, 5.0]          # [1/s^2]
    pid_kd: [0.1, 0.1, 0.0]            # [-]
    pid_integrator_limit: [0.5, 0.5, 0.5]   # [rad]
    pid_derivative_cutoff_hz: 20.0
    torque_limit: [2.0, 2.0, 0.4]      # [N m]
    yaw_damping_time_constant: 1.0     # [s] spin damping when yaw is given up
    # Mixer (Eq 8/47): lost below this effectiveness; yaw given up below the other.
    complete_loss_effectiveness: 0.45  # loss above ~55 % (yaw given up): switched off, three rotors
    yaw_giveup_effectiveness: 0.45     # "above ~50 %": margin for the FDI estimate error
    # Three-rotor flight (core/complete_loss.py, docs/control.md "Complete loss"):
    # reduced-attitude LQR on [p, q, h_x, h_y, tau_x, tau_y], gain-scheduled on the spin.
    complete_loss_law: true
    complete_loss_cone_deg: 10.0       # [deg] primary axis lean towards the opposite rotor
    complete_loss_rotor_inertia: 6.8e-5   # [kg m^2] J_T (the law models the rotor gyro)
    complete_loss_direction_weight: 400.0
    complete_loss_rate_weight: 0.25
    complete_loss_torque_weight: 4.0
    complete_loss_design_discount: 3.0  # [1/s] lets the LQR leave the r = 0 invariant alone
    complete_loss_torque_limit: 1.0     # [N m]
    complete_loss_max_tilt_deg: 5.0     # [deg] steering of the spin axis (costs lift)
    complete_loss_steer_spin: [14.0, 19.0]  # [rad/s] steering ramps in over this spin
