description: "Fig. 11: 30 % loss on motor 1, adaptive NDI rate loop against the PID baseline"
duration_s: 25.0
mode: lockstep
seed: 11
world: open_field
initial_position: [0.0, 0.0, 2.0]
noise: true
fdi: true
faults:
  - {t: 10.0, motor: 1, loss: 0.3}
mission:
  waypoints: [0.0, 0.0, 3.0, 4.0, 0.0, 3.0, 4.0, 4.0, 3.0]
  cruise_speed_mps: 1.0
  heading_rate_radps: 0.05
  on_fault: continue
end: {on_landed: false}
variants:
  - {name: adaptive, rate_loop: adaptive_ndi}
  - {name: pid, rate_loop: pid}
