# The base scenario of bench/campaigns/control.yaml: 2 m above the open field, no fault
# (each case brings its own), 20 s, the position controller's waypoint run (x, y, h
# waypoints, 4 s minimum-jerk segments, heading rate 0.1 rad/s) that the cases' reference
# 'waypoints' flies (core/references.py).
description: "Waypoint tracking at 2-3 m, no fault: the base of bench/campaigns/control.yaml"
duration_s: 20.0
mode: lockstep
seed: 1
world: open_field
initial_position: [0.0, 0.0, 2.0]
noise: true
rate_loop: adaptive_ndi
fdi: true
mission:
  waypoints: [0.0, 0.0, 2.0]
  on_fault: continue
end: {on_landed: false}
parameters:
  position_controller:
    waypoints: [0.0, 0.0, 2.0, 2.0, 0.0, 3.0, 2.0, 2.0, 3.0, 0.0, 2.0, 2.5, 0.0, 0.0, 2.0,
                1.0, 1.0, 2.5]
    waypoint_segment_s: 4.0
    yaw_rate: 0.1
