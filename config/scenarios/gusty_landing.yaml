description: "Issue 21: the emergency landing in moderate Dryden turbulence with a 5 m/s mean wind and two 1-cosine gusts; 40 % loss on motor 2, detected, reconfigured, landed"
duration_s: 60.0
mode: lockstep
seed: 42
world: park
initial_position: [0.0, 0.0, 0.0]
noise: true
rate_loop: adaptive_ndi
fdi: true
faults:
  - {t: 14.0, motor: 2, loss: 0.4}
mission:
  # The emergency_landing mission, flown in wind.
  waypoints: [0.0, 0.0, 8.0, 12.0, 0.0, 8.0, 12.0, 12.0, 8.0, 0.0, 12.0, 8.0]
  cruise_speed_mps: 2.0
  heading_rate_radps: 0.0
  on_fault: land
parameters:
  sim:
    # Wind from the west-south-west (blowing towards +x, the survey leg's direction).
    wind_speed: 5.0
    wind_direction_deg: 250.0
    turbulence: moderate
    rotor_inflow: 0.000529        # the S500 estimate (core/wind.py S500_ROTOR_INFLOW)
    # Two gusts of the moderate turbulence's sigma_u at low altitude (3.0 m/s): one on the
    # survey leg, one during the emergency descent.
    gust_times: [9.0, 20.0]
    gust_amplitudes: [3.0, 3.0]
    gust_durations: [2.0, 1.5]
    gust_directions_deg: [180.0, 300.0]
end: {on_landed: true, settle_s: 1.0}
