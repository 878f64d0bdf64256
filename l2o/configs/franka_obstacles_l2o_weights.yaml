# Beyond the paper (session 6): the Franka Obstacles learner fed softmax sample weights at
# the expert's temperature instead of costs (the `learned_weights` plugin), fitted on the
# one-core bootstrap only (behaviour cloning: DAgger iteration 0, no rollouts).
#
# Why: tools/imitation_probe.py on the M = 512 learner of franka_obstacles_l2o_gpu.yaml
# showed that at M = 512 the expert's update is a linear function of these weights (MPPI
# over the learner's 514 candidates at temperature 0.01 has imitation loss 0; a linear
# probe on the weights explains 98.6 % of the expert's first five steps), while the
# cost-input network, after 2 DAgger iterations on a GPU, stayed at 0.078 (keeping the
# shifted mean: 0.089): it did not find the sharp soft-argmin itself.
#
# How it was run (2026-12-13, 2-core VM, one core each), on copies of the one-core run's
# bootstrap (runs/train_franka_obstacles_l2o/bootstrap, 64 episodes):
#   l2o --threads 1 train franka_obstacles_l2o --resume 'train.learner_samples=[512]' train.iterations=0 \
#     'train.learner={name: learned_weights, hidden: 4096, dropout: 0.1, temperature: 0.01}' \
#     --run-dir runs/train_obst_weights_m512          (and the same with 256, 128)
# which is this file's schedule; `l2o train franka_obstacles_l2o_weights` collects its own
# bootstrap first (~30 minutes on one core). Measured: README, "Franka Obstacles learners
# for 32-512 samples": 30 test episodes at 512 / 256 / 128 samples, 73.33 / 33.33 /
# 33.33 % (tuned MPPI 73.33 / 76.67 / 70.00 %).
include: franka_obstacles_l2o.yaml
train:
  learner_samples: [512, 256, 128]
  iterations: 0
  learner: {name: learned_weights, hidden: 4096, dropout: 0.1, temperature: 0.01}
eval:
  methods:
    mppi: {}
    l2o: {tuned: runs/train_franka_obstacles_l2o_weights/learned.yaml, samples: [512, 256, 128]}
