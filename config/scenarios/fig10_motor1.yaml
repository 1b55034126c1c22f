description: "Paper scenario 2 (Fig. 10): 30, 40 and 50 % loss on motor 1 at t = 10 s"
duration_s: 25.0
mode: lockstep
seed: 10
world: open_field
initial_position: [0.0, 0.0, 2.0]
noise: true
rate_loop: adaptive_ndi
fdi: true
faults:
  - {t: 10.0, motor: 1, loss: 0.4}
mission:
  waypoints: [0.0, 0.0, 3.0, 4.0, 0.0, 3.0, 4.0, 4.0, 3.0]
  cruise_speed_mps: 1.0
  heading_rate_radps: 0.05
  on_fault: continue
end: {on_landed: false}
variants:
  - {name: loss30, faults: [{t: 10.0, motor: 1, loss: 0.3}]}
  - {name: loss40, faults: [{t: 10.0, motor: 1, loss: 0.4}]}
  - {name: loss50, faults: [{t: 10.0, motor: 1, loss: 0.5}]}
