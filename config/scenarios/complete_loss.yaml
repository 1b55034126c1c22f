description: "The demo's survey mission with motor 2 lost completely mid-flight: yaw given up, flown on three rotors (spinning), landed at a site near where it stopped"
duration_s: 120.0
mode: lockstep
seed: 42
world: park
initial_position: [0.0, 0.0, 0.0]
noise: true
rate_loop: adaptive_ndi
fdi: true
faults:
  - {t: 14.0, motor: 2, loss: 1.0}
mission:
  # As emergency_landing.yaml. A complete loss lands at once: a site within 4 m if one is
  # tracked, else in place; the plan waits while the spinning vehicle drifts (docs/aela.md).
  waypoints: [0.0, 0.0, 8.0, 12.0, 0.0, 8.0, 12.0, 12.0, 8.0, 0.0, 12.0, 8.0]
  cruise_speed_mps: 2.0
  heading_rate_radps: 0.0
  on_fault: land
end: {on_landed: true, settle_s: 1.0}
