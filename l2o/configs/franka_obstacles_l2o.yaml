# Learned optimizer for Franka Obstacles (L2O-MPC, issue 5), compute-matched for one core
# of a 2-core CPU: the paper's expert (MPPI, 512 samples) and width (4096) and lr (1e-4),
# with the DAgger schedule cut to what one core finishes in about an hour per learner.
# Run:  l2o train franka_obstacles_l2o   then   l2o eval franka_obstacles_l2o
#
# OUTCOME (2026-12-13, measured): training 4402 s on one core of the shared 2-core VM
# (bootstrap 1689 s); 30 test episodes at M = 16: 26.67 % (tuned MPPI 30.00 %, the paper's
# L2O 46.67 %), 5 of 30 episodes collided (MPPI none); generalisation set 20.00 % (MPPI
# 13.33 %). Below MPPI: see the README's Franka Obstacles section for what was learned.
#
# As in the paper: expert = MPPI with 512 samples (its parameters pinned here: noise std
# 0.03, temperature 0.01, tuned/franka_obstacles.yaml's values for N = 512 as of
# 2026-12-13, which are N = 128's tuned values); learner = the gated update over the whole
# horizon, 2 hidden layers of width 4096, ReLU, dropout 0.1, Adam lr 1e-4; the learner
# reads the costs of the first M of the expert's 512 scrambled-Halton spline samples plus
# the shifted-mean and previous-best candidates (what its own M-sample controller evaluates
# at test time) and the previous best's control sequence.
#
# Compute matching (paper -> here), and why (one core, measured 2026-12-13): the expert
#   costs ~26 ms per environment step (512 samples x 30 steps, with the sphere-obstacle
#   collision cost) and one Adam step of the 4096-wide network at batch 128 ~0.38 s.
#   learner_samples 512 ... 16 -> 16 (then 32): where tuned MPPI falls furthest below the
#     paper's learner (test: 30 % at 16, 70 % at 32; paper L2O 46.67 / 66.67 %).
#   bootstrap 1024 episodes -> 64 (56 train + 8 validation, 600 steps each = 38k rows),
#     ~17 minutes of expert rollouts, shared by every M.
#   20 iterations x 128 rollouts, beta 0.8^k -> 2 x 32, beta 0.5^k.
#   1000 epochs at batch 8 -> at most 1200 Adam steps at batch 128 per iteration (the
#     network and Adam state carry over); the validation-best network is kept.
#   cost input: min-max scaled costs plus the log lowest cost (cost_norm: minmax), as the
#     Reacher learner (franka_reacher_l2o.yaml says why).
include: franka_obstacles.yaml
train:
  name: dagger
  learner_samples: [16]
  expert_samples: 512
  expert:
    controller: {noise_std: 0.03}
    update: {name: mppi, temperature: 0.01}
  bootstrap_episodes: 64
  val_fraction: 0.125
  rollout_batch: 64
  iterations: 2
  rollouts: 32
  beta: 0.5
  mixing: step
  validation: aggregate
  epochs: 20
  max_steps: 1200
  batch_size: 128
  lr: 1.0e-4
  learner: {name: learned, hidden: 4096, dropout: 0.1, cost_norm: minmax}
eval:
  samples: [512, 256, 128, 64, 32, 16]
  episodes: 30
  methods:
    mppi: {}
    l2o: {tuned: runs/train_franka_obstacles_l2o/learned.yaml, samples: [16]}
