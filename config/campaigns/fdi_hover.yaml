# FDI at hover like bench/fdi_campaign.py's hover cells: motors 1-4 x losses 10-50 % and
# 100 % x 5 fault times drawn on the 10 ms sample grid in [2, 6) s, 0.5 s flown after the
# latest fault (120 runs; a few seconds each on one core).
#   quadftc campaign fdi_hover --out out/campaigns/fdi_hover
description: "FDI at hover: 4 motors x 6 losses x 5 random fault times"
scenario: hover_fault
seed: 2021
duration_s: 6.5
count: 5
vary:
  motor: [1, 2, 3, 4]
  loss: [0.1, 0.2, 0.3, 0.4, 0.5, 1.0]
  fault_t: {uniform: [2.0, 5.99], grid: 0.01}
