description: "Hover at 2 m, 40 % loss on motor 2 at t = 5 s (short smoke run)"
duration_s: 10.0
mode: lockstep
seed: 3
world: open_field
initial_position: [0.0, 0.0, 2.0]
noise: true
rate_loop: adaptive_ndi
fdi: true
faults:
  - {t: 5.0, motor: 2, loss: 0.4}
mission:
  waypoints: [0.0, 0.0, 2.0]
  cruise_speed_mps: 1.0
  heading_rate_radps: 0.0
  on_fault: continue
end: {on_landed: false}
