description: "Fig. 7: 0, 5 and 10 % loss on motor 2 without FDI (no fault-aware mixing)"
duration_s: 25.0
mode: lockstep
seed: 7
world: open_field
initial_position: [0.0, 0.0, 2.0]
noise: true
rate_loop: adaptive_ndi
fdi: false
mission:
  waypoints: [0.0, 0.0, 3.0, 4.0, 0.0, 3.0, 4.0, 4.0, 3.0]
  cruise_speed_mps: 1.0
  heading_rate_radps: 0.05
  on_fault: continue
end: {on_landed: false}
variants:
  - {name: loss0, faults: []}
  - {name: loss5, faults: [{t: 10.0, motor: 2, loss: 0.05}]}
  - {name: loss10, faults: [{t: 10.0, motor: 2, loss: 0.10}]}
