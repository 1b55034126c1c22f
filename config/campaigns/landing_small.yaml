# The demo's emergency landing (config/scenarios/emergency_landing.yaml: park survey,
# supervisor with the camera) with the fault on each motor at 30 % and 50 %, at a random
# time during the survey legs: 8 runs, each ending 1 s after its touchdown.
#   quadftc campaign landing_small
description: "Emergency landing: 4 motors x 30/50 % at a random time in the survey"
scenario: emergency_landing
seed: 5
count: 1
vary:
  motor: [1, 2, 3, 4]
  loss: [0.3, 0.5]
  fault_t: {uniform: [9.0, 20.0], grid: 0.01}
