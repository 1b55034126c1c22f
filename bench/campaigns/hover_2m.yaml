# The base scenario of the bench campaigns that fly a headless reference (fdi.yaml): 2 m
# above the open field, no fault scheduled (each case brings its own), ended by duration.
description: "Hover at 2 m, no fault: the base of bench/campaigns/fdi.yaml"
duration_s: 10.0
mode: lockstep
seed: 1
world: open_field
initial_position: [0.0, 0.0, 2.0]
noise: true
rate_loop: adaptive_ndi
fdi: true
mission:
  waypoints: [0.0, 0.0, 2.0]
  cruise_speed_mps: 1.0
  heading_rate_radps: 0.0
  on_fault: continue
end: {on_landed: false}
