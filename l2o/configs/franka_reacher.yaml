# Franka Reacher (franka_reacher-v2) with MPPI: the paper's baseline.
# Sampler: Halton knots through a cubic B-spline, scrambled: unscrambled Halton points in
# 5 knots x 7 joints = 35 dimensions are strongly correlated across the high prime bases
# (the first 16 points all fall below 0.1 there), so every sample pushes the arm the
# same way. The controller also evaluates the shifted mean and the shifted previous best.
# Defaults below are the untuned starting point; `l2o eval` uses the per-N parameters of
# tuned/franka_reacher.yaml (`l2o tune franka_reacher`, 30 validation episodes per point).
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
  # Per-N MPPI parameters found by `l2o tune franka_reacher` (see the file's header).
  tuned: tuned/franka_reacher.yaml
tune:
  samples: [64, 32, 16, 8, 4, 2]
  episodes: 30
  grid:
    controller.noise_std: [0.02, 0.03, 0.045]
    update.temperature: [0.003, 0.01, 0.03, 0.1, 1.0]
  output: runs/tune_franka/tuned.yaml
