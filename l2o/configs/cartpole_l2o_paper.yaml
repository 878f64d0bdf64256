# Learned optimizer for Cartpole with the paper's training schedule (Sacks & Boots 2022,
# Sec. IV "Training Details"): bootstrap 1024 expert-only trajectories, DAgger for 20
# iterations x 128 rollouts with beta_k = 0.8^k, Adam lr 1e-3, 1000 epochs per iteration
# at batch size 8, 2 x 1024 ReLU MLP with dropout 0.1, best-by-validation carried on.
# This is days of CPU time; cartpole_l2o.yaml is the compute-matched default.
include: cartpole.yaml
train:
  name: dagger
  learner_samples: [8, 4, 2]
  expert_samples: 8
  bootstrap_episodes: 1024
  val_fraction: 0.1
  rollout_batch: 128
  iterations: 20
  rollouts: 128
  beta: 0.8
  mixing: step
  epochs: 1000
  batch_size: 8
  lr: 1.0e-3
  learner: {name: learned, hidden: 1024, dropout: 0.1}
eval:
  samples: [8, 4, 2]
  episodes: 30
  methods:
    mppi: {}
    l2o: {tuned: runs/train_cartpole_l2o_paper/learned.yaml}
