# The project's Table 2 (quadftc calibrate-fdi): EKF one-sample rate jump
# [deg/s] at the first sample after a loss injected at hover. Generated,
# do not edit by hand; docs/fdi.md shows it next to the paper's.
ts_s: 0.01
seeds: 64
condition: hover at 2 m, sensor noise on, EKF rates
convention: 'FLU body (REP-103): motor 1 front dq>0, 2 left dp<0, 3 rear dq<0, 4 right
  dp>0; the paper''s Table 2 has the opposite signs'
paper_signs:
  motor_1: dq < 0
  motor_2: dp > 0
  motor_3: dq > 0
  motor_4: dp < 0
max_rel_err_vs_paper: 0.0421
motors:
  motor_1:
    axis: q
    sign: 1
    jumps:
      '0.10':
        jump_dps: 2.472
        jump_std_dps: 0.171
        paper_dps: 2.55
        rel_err_vs_paper: 0.0306
      '0.20':
        jump_dps: 4.941
        jump_std_dps: 0.167
        paper_dps: 5.1
        rel_err_vs_paper: 0.0312
      '0.30':
        jump_dps: 7.41
        jump_std_dps: 0.164
        paper_dps: 7.66
        rel_err_vs_paper: 0.0326
      '0.40':
        jump_dps: 9.879
        jump_std_dps: 0.162
        paper_dps: 9.87
        rel_err_vs_paper: 0.0009
      '0.50':
        jump_dps: 12.348
        jump_std_dps: 0.162
        paper_dps: 12.62
        rel_err_vs_paper: 0.0216
  motor_2:
    axis: p
    sign: -1
    jumps:
      '0.10':
        jump_dps: -2.604
        jump_std_dps: 0.218
        paper_dps: 2.55
        rel_err_vs_paper: 0.0212
      '0.20':
        jump_dps: -5.165
        jump_std_dps: 0.214
        paper_dps: 5.1
        rel_err_vs_paper: 0.0127
      '0.30':
        jump_dps: -7.725
        jump_std_dps: 0.211
        paper_dps: 7.66
        rel_err_vs_paper: 0.0085
      '0.40':
        jump_dps: -10.286
        jump_std_dps: 0.209
        paper_dps: 9.87
        rel_err_vs_paper: 0.0421
      '0.50':
        jump_dps: -12.846
        jump_std_dps: 0.209
        paper_dps: 12.62
        rel_err_vs_paper: 0.0179
  motor_3:
    axis: q
    sign: -1
    jumps:
      '0.10':
        jump_dps: -2.468
        jump_std_dps: 0.177
        paper_dps: 2.55
        rel_err_vs_paper: 0.0322
      '0.20':
        jump_dps: -4.939
        jump_std_dps: 0.18
        paper_dps: 5.1
        rel_err_vs_paper: 0.0316
      '0.30':
        jump_dps: -7.41
        jump_std_dps: 0.183
        paper_dps: 7.66
        rel_err_vs_paper: 0.0326
      '0.40':
        jump_dps: -9.881
        jump_std_dps: 0.188
        paper_dps: 9.87
        rel_err_vs_paper: 0.0011
      '0.50':
        jump_dps: -12.352
        jump_std_dps: 0.193
        paper_dps: 12.62
        rel_err_vs_paper: 0.0212
  motor_4:
    axis: p
    sign: 1
    jumps:
      '0.10':
        jump_dps: 2.518
        jump_std_dps: 0.221
        paper_dps: 2.55
        rel_err_vs_paper: 0.0125
      '0.20':
        jump_dps: 5.079
        jump_std_dps: 0.22
        paper_dps: 5.1
        rel_err_vs_paper: 0.0041
      '0.30':
        jump_dps: 7.64
        jump_std_dps: 0.22
        paper_dps: 7.66
        rel_err_vs_paper: 0.0026
      '0.40':
        jump_dps: 10.202
        jump_std_dps: 0.221
        paper_dps: 9.87
        rel_err_vs_paper: 0.0336
      '0.50':
        jump_dps: 12.769
        jump_std_dps: 0.222
        paper_dps: 12.62
        rel_err_vs_paper: 0.0118
