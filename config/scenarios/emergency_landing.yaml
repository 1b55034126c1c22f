description: "The demo: a survey mission, 40 % loss on motor 2 mid-flight, detected, reconfigured, landed at a clear site"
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
  # Take off to 8 m, then fly a survey leg; on a fault the supervisor lands at a free site.
  waypoints: [0.0, 0.0, 8.0, 12.0, 0.0, 8.0, 12.0, 12.0, 8.0, 0.0, 12.0, 8.0]
  cruise_speed_mps: 2.0
  heading_rate_radps: 0.0
  on_fault: land
end: {on_landed: true, settle_s: 1.0}
