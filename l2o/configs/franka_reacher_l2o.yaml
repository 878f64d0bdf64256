# The recommended learned optimizer for Franka Reacher (L2O-MPC): DAgger against an MPPI
# expert with 64 samples (noise std 0.03, temperature 0.01), one learner per sample count
# 64-2, a gated update over the whole horizon (2 hidden layers of width 1024, dropout 0.1),
# Adam lr 1e-4, at most 1200 steps at batch 128 per iteration. Width 1024, not the 2048 of
# earlier runs: six learners shipped as float16 then fit l2o's 60 MB budget (4.3 MB each);
# the width was chosen on validation episodes
# (docs/experiments/2026-12-16-franka-reacher-width.md).
# Compute-matched for a CPU: 96 bootstrap episodes, 2 iterations x 32 rollouts, beta 0.5^k
# (the paper: 1024 episodes, 20 iterations x 128 rollouts, beta 0.8^k). The learner reads
# the costs of the first M of the expert's Halton-spline samples plus the shifted-mean and
# previous-best candidates, min-max scaled (cost_norm: minmax), and the previous best's
# control sequence.
#   l2o train franka_reacher_l2o      then      l2o eval franka_reacher_l2o
#   (or, with the shipped learners:  l2o eval franka_reacher_l2o --pretrained)
include: franka_reacher.yaml
train:
  name: dagger
  learner_samples: [64, 32, 16, 8, 4, 2]
  expert_samples: 64
  expert:
    controller: {noise_std: 0.03}
    update: {name: mppi, temperature: 0.01}
  bootstrap_episodes: 96
  val_fraction: 0.125
  rollout_batch: 96
  iterations: 2
  rollouts: 32
  beta: 0.5
  mixing: step
  validation: aggregate
  epochs: 20
  max_steps: 1200
  batch_size: 128
  lr: 0.0001
  learner: {name: learned, hidden: 1024, dropout: 0.1, cost_norm: minmax}
eval:
  samples: [64, 32, 16, 8, 4, 2]
  episodes: 30
  methods:
    mppi: {}
    l2o:
      tuned: runs/train_franka_reacher_l2o/learned.yaml
