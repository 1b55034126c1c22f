description: "Paper scenario 1 (Fig. 9): 40 % thrust loss on motor 2 at t = 10 s while tracking"
duration_s: 25.0
mode: lockstep
seed: 9
world: open_field
initial_position: [0.0, 0.0, 2.0]
noise: true
rate_loop: adaptive_ndi
fdi: true
faults:
  - {t: 10.0, motor: 2, loss: 0.4}
mission:
  # x, y, z triples [m, map], flown in order at the cruise speed, holding the last one.
  waypoints: [0.0, 0.0, 3.0, 4.0, 0.0, 3.0, 4.0, 4.0, 3.0]
  cruise_speed_mps: 1.0
  heading_rate_radps: 0.05
  on_fault: continue
end: {on_landed: false}
