# PPO fine-tuning of the Franka Obstacles DAgger learner at M = 16 samples (issue 5; the
# recipe of franka_reacher_ppo.yaml, see l2o/trainers/ppo.py). Needs the DAgger run first:
#   l2o train franka_obstacles_l2o
#   l2o train franka_obstacles_ppo
#   l2o eval franka_obstacles_ppo
#
# OUTCOME (2026-12-13, measured, 2-core VM): 4284 s; the validation-selected iterate
# (it 7, 23.33 % on validation) scored 23.33 % on the 30 test episodes (DAgger 26.67 %,
# MPPI 30.00 %), 6 collided: PPO did not help here. From the GPU-trained learner (43.33 %
# on test; train.init_checkpoint=runs/train_franka_obstacles_l2o_gpu_h100/M{num_samples}/final.pt)
# 10 iterations gave 30.00 % on test. docs/rl.md has every run and variant.
#
# Why: the DAgger learner imitates an expert that averages 514 candidates at temperature
# 0.01, i.e. nearly picks its best one; from the costs of 16 of them that pick is close to
# unpredictable, and the fitted network stays near "keep the shifted mean" (its imitation
# loss on the bootstrap's validation rows is 0.087 against 0.094 for the unchanged shifted
# mean and 0.138 for 16-sample MPPI). PPO instead optimises the closed loop itself.
#
# The reward is minus the end effector's distance to the goal (the plant's reward) minus
# 50 / m times the clearance hinge max(0, 0.02 m - clearance) of the robot's sphere set (the
# task's reward_collision_weight; success is still judged by FCL and the controller's cost
# is unchanged), times reward_scale.
include: franka_obstacles.yaml
task: {reward_collision_weight: 50.0}
train:
  name: ppo
  learner_samples: 16
  init_checkpoint: runs/train_franka_obstacles_l2o/M{num_samples}/final.pt
  iterations: 20
  episodes: 16
  epochs: 4
  minibatch: 256
  lr: 1.0e-5
  critic_lr: 1.0e-3
  critic_warmup: 2
  init_std: 0.03
  reward_scale: 0.1
  select_every: 2
  select_episodes: 30
  collection: {workers: 1, backend: local}
eval:
  samples: [16]
  episodes: 30
  methods:
    mppi: {}
    dagger: {tuned: runs/train_franka_obstacles_l2o/learned.yaml, samples: [16]}
    dagger_ppo: {tuned: runs/train_franka_obstacles_ppo/learned.yaml, samples: [16]}
