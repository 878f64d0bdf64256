# PPO fine-tuning of the Franka Reacher DAgger learners at M = 8 and M = 4 samples (issue 7;
# the recipe of cartpole_ppo.yaml, see l2o/trainers/ppo.py). Needs the DAgger run first:
#   l2o train franka_reacher_l2o_slow
#   l2o train franka_reacher_ppo                         (M = 8)
#   l2o train franka_reacher_ppo train.learner_samples=4 train.episodes=32 train.iterations=12 \
#       --run-dir runs/train_franka_reacher_ppo_m4
#   l2o eval franka_reacher_ppo
#
# At M = 4 the defaults below (16 episodes per iteration, 20 iterations) ended at 3.33 % on
# the test episodes (DAgger 33.33 %); 32 episodes per iteration for 12 iterations (384
# episodes in all vs 320, each gradient step on twice the data), chosen on validation
# among three variants, gave 40.00 %; training seeds 1, 2, 3 of it gave 23.33 / 40.00 /
# 16.67 % (mean of four 30.0 %, DAgger 33.33 %): at 4 samples PPO does not beat DAgger
# (see docs/rl.md). At M = 8 the defaults gave 80.00 % and, with train.seed=1, 70.00 %
# (DAgger 50.00 %).
#
# The policy is the DAgger network (a Gaussian around its gated update); the reward is minus
# the end effector's distance to the goal in metres (the plant's reward), times
# reward_scale; the critic trains alone for the first 2 iterations.
include: franka_reacher.yaml
train:
  name: ppo
  learner_samples: 8
  init_checkpoint: runs/train_franka_reacher_l2o_slow/M{num_samples}/final.pt
  iterations: 20
  episodes: 16
  epochs: 4
  minibatch: 256
  lr: 1.0e-5
  critic_lr: 1.0e-3
  critic_warmup: 2
  init_std: 0.03
  reward_scale: 0.1
  # final.pt = the iterate with the best success on the 30 validation episodes, checked
  # every 2 iterations (the training episodes' success swings by 20-30 points between
  # iterations; the last iterate is kept in policy.pt).
  select_every: 2
  select_episodes: 30
  collection: {workers: 1, backend: local}
eval:
  samples: [8, 4]
  episodes: 30
  methods:
    mppi: {}
    dagger: {tuned: runs/train_franka_reacher_l2o_slow/learned.yaml, samples: [8, 4]}
    dagger_ppo: {tuned: runs/train_franka_reacher_ppo/learned.yaml, samples: [8]}
    dagger_ppo_m4: {tuned: runs/train_franka_reacher_ppo_m4/learned.yaml, samples: [4]}
