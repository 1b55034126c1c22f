# S500 airframe (Asadi, Ahmadi & Nabavi 2021, Table 1) and the motor model the paper leaves
# open. Two sections: `truth` is what the simulator flies; `nominal` is what the estimator
# and controllers believe. Keeping them apart makes model mismatch data, not code.
# Units are SI except where a key's name says otherwise (rpm-based coefficients are the
# paper's; the code converts them to rad/s).
truth:
  mass_kg: 1.6
  gravity_mps2: 9.81
  thrust_coefficient_n_per_rpm2: 4.068e-7      # T = b * Omega^2, Omega in rpm
  drag_torque_coefficient_nm_per_rpm2: 8.43e-9 # Q = d * Omega^2
  arm_length_m: 0.243
  inertia_kgm2: [0.0213, 0.0221, 0.028]        # Ixx, Iyy, Izz, body FLU principal axes
  rotor_inertia_kgm2: 6.8e-5                   # J_T, gyroscopic term
  translational_drag_n_per_mps: [5.5e-4, 5.5e-4, 6.3e-4]   # kx, ky, kz
  rotational_drag_nm_per_rad2ps2: [5.5e-4, 5.5e-4, 6.35e-4] # k_phi, k_theta, k_psi
  # Motor model (the paper gives none). Omega_i = K w0 / (s + w0) * u_ic, then saturation.
  # w0 = 30 rad/s (time constant 33 ms): typical of a 650 kV motor on an 11-inch prop.
  motor_bandwidth_radps: 30.0
  motor_gain: 1.0                              # K: unity DC gain, command is a speed
  # Omega_max = 4500 rpm gives T_max = 8.24 N = 2.10 x hover thrust: a motor with a 50 %
  # loss needs sqrt(2) x hover speed (4392 rpm) and still fits, above 50 % it saturates,
  # as the paper states.
  motor_speed_max_rpm: 4500.0
  motor_speed_min_rpm: 0.0
  # Vehicle footprint for ground contact and landing clearance.
  body_radius_m: 0.35
nominal:
  # What the controllers and estimator assume: Table 1 without the drag and gyroscopic
  # terms (the paper's "model uncertainty"), and without the motor lag.
  mass_kg: 1.6
  gravity_mps2: 9.81
  thrust_coefficient_n_per_rpm2: 4.068e-7
  drag_torque_coefficient_nm_per_rpm2: 8.43e-9
  arm_length_m: 0.243
  inertia_kgm2: [0.0213, 0.0221, 0.028]
  rotor_inertia_kgm2: 0.0
  translational_drag_n_per_mps: [0.0, 0.0, 0.0]
  rotational_drag_nm_per_rad2ps2: [0.0, 0.0, 0.0]
  motor_bandwidth_radps: 30.0
  motor_gain: 1.0
  motor_speed_max_rpm: 4500.0
  motor_speed_min_rpm: 0.0
  body_radius_m: 0.35
