# Franka Obstacles (franka_obstacles-v1) with MPPI: the paper's baseline on its third task.
# Same sampler and controller as the reacher (scrambled Halton knots through a cubic
# B-spline, the shifted mean and previous best also evaluated); the task adds two spheres
# and the collision cost. Defaults below are the untuned starting point; `l2o eval` uses the
# per-N parameters of tuned/franka_obstacles.yaml (`l2o tune franka_obstacles`, 30
# validation episodes per point; see that file's `note` for which N ran which grid).
# Held-out three-obstacle set: `l2o eval franka_obstacles eval.split=generalization`.
task: {name: franka_obstacles}
controller:
  horizon: 30
  noise_std: 0.03
  tail: zero
  include_mean: true
  include_best: true
sampler: {name: bspline, num_knots: 5, degree: 3, base: {name: halton, scramble: true}}
update: {name: mppi, temperature: 0.01}
eval:
  samples: [512, 256, 128, 64, 32, 16]
  episodes: 30
  # Per-N MPPI parameters found by `l2o tune franka_obstacles` (see the file's header).
  tuned: tuned/franka_obstacles.yaml
tune:
  samples: [512, 256, 128, 64, 32, 16]
  episodes: 30
  grid:
    controller.noise_std: [0.02, 0.03, 0.05]
    update.temperature: [0.01, 0.03]
  output: runs/tune_franka_obstacles/tuned.yaml
