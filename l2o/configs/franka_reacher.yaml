# Franka Reacher (franka_reacher-v1) with MPPI: the paper's baseline.
# Sampler: Halton knots through a cubic B-spline, scrambled: unscrambled Halton points in
# 5 knots x 7 joints = 35 dimensions are strongly correlated across the high prime bases
# (the first 16 points all fall below 0.1 there), so every sample pushes the arm the
# same way. The controller also evaluates the shifted mean and the shifted previous best.
# noise_std 0.03: best at N = 64 and 32 in a short tune (8 validation episodes, grid
# 0.015-0.1); not calibrated further: see the report of issue 4.
task: {name: franka_reacher}
controller:
  horizon: 30
  noise_std: 0.03
  tail: zero
  include_mean: true
  include_best: true
sampler: {name: bspline, num_knots: 5, degree: 3, base: {name: halton, scramble: true}}
update: {name: mppi, temperature: 1.0}
eval:
  samples: [64, 32, 16, 8, 4, 2]
  episodes: 30
tune:
  samples: [64, 32, 16, 8, 4, 2]
  episodes: 10
  grid:
    controller.noise_std: [0.03, 0.05, 0.1]
    update.temperature: [0.3, 1.0, 3.0]
  output: runs/tune_franka/tuned.yaml
