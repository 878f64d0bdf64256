# Beyond the paper (session 7): the `learned_residual` Franka Obstacles learner (MPPI's
# step at temperature 0.01 plus a learned correction that starts at zero; see
# franka_obstacles_l2o_residual_gpu.yaml for why) fitted by behaviour cloning only (DAgger
# iteration 0, no rollouts) on one CPU core: the one-core schedule of
# franka_obstacles_l2o.yaml with this learner, as franka_obstacles_l2o_weights.yaml does
# for the weights input.
#
# How it was run (2026-12-13, 2-core VM, one core each), on copies of the one-core run's
# bootstrap (runs/train_franka_obstacles_l2o/bootstrap, 64 episodes, 33600 training rows):
#   l2o --threads 1 train franka_obstacles_l2o --resume 'train.learner_samples=[M]' train.iterations=0 \
#     'train.learner={name: learned_residual, hidden: 4096, dropout: 0.1, temperature: 0.01}' \
#     --run-dir runs/train_obst_resid_mM          (M = 256, 128, 64, 32)
# which is this file's schedule; `l2o train franka_obstacles_l2o_residual` collects its
# own bootstrap first (~30 minutes on one core).
# OUTCOME (measured, 30 test episodes, CPU; README, "Beyond the paper: a learned
# correction of MPPI's step"): 80.00 / 76.67 / 70.00 / 63.33 % at 256 / 128 / 64 / 32
# samples (tuned MPPI 76.67 / 70.00 / 63.33 / 70.00; the weights-input learner from
# scratch on the same data 33.33 % at 256 and 128); training 643-1017 s per M.
include: franka_obstacles_l2o.yaml
train:
  learner_samples: [256, 128, 64, 32]
  iterations: 0
  learner: {name: learned_residual, hidden: 4096, dropout: 0.1, temperature: 0.01}
eval:
  methods:
    mppi: {}
    l2o: {tuned: runs/train_franka_obstacles_l2o_residual/learned.yaml, samples: [256, 128, 64, 32]}
