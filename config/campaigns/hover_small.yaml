# 8 runs of the hover_fault scenario (config/scenarios/hover_fault.yaml): motors 1-4 x two
# losses, the fault at 5 s, flown to 6 s. A smoke campaign: seconds per run.
#   quadftc campaign hover_small
description: "Hover fault on each motor at 30 % and 60 %, 1 s after the fault"
scenario: hover_fault
seed: 19
duration_s: 6.0
vary:
  motor: [1, 2, 3, 4]
  loss: [0.3, 0.6]
