# The base scenario of bench/campaigns/landing.yaml: a mission flight from the ground with
# the supervisor (config/supervisor.yaml, only the waypoints replaced by each case) and its
# camera, 150 s at most, ended 1 s after the touchdown once LANDED. Each case brings its
# world, take-off point, route, fault and noise seed.
description: "Mission flight with the supervisor: the base of bench/campaigns/landing.yaml"
duration_s: 150.0
mode: lockstep
seed: 1
world: park
initial_position: [0.0, 0.0, 0.0]
noise: true
rate_loop: adaptive_ndi
fdi: true
mission:
  waypoints: [0.0, 0.0, 8.0, 12.0, 0.0, 8.0, 12.0, 12.0, 8.0, 0.0, 12.0, 8.0]
end: {on_landed: true, settle_s: 1.0}
