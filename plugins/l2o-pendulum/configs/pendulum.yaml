# Pendulum swing-up (the l2o-pendulum example plugin) with MPPI on Halton B-spline samples.
# Tuned by hand on the validation seed (temperature 0.1 vs 0.03, 30 episodes).
# Run: l2o eval plugins/l2o-pendulum/configs/pendulum.yaml --samples 8,4,2
task: {name: pendulum}
controller:
  horizon: 30
  noise_std: 2.0
  include_mean: true
  include_best: true
sampler: {name: bspline, num_knots: 5, degree: 3, base: {name: halton}}
update: {name: mppi, temperature: 0.03, normalize_costs: minmax}
eval:
  samples: [8, 4, 2]
  episodes: 30
tune:
  samples: [8, 4, 2]
  episodes: 30
  grid:
    update.temperature: [0.03, 0.1]
    controller.noise_std: [1.0, 2.0]
  output: runs/tune_pendulum/tuned.yaml
