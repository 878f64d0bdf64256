# franka_reacher_l2o_slow.yaml with its DAgger schedule run to 6 iterations instead of 2
# (session 6, 2026-12-13): the same expert, network, lr and per-iteration budget, and the
# same beta 0.5^k continued (iterations 3-6: beta 0.125, 0.0625, 0.031, 0.016).
#
# Why: in the 2-iteration run the validation loss of M = 16 and 8 was still falling at
# its last iteration (0.089 -> 0.080 and 0.094 -> 0.093), and the learners stayed below
# the paper's L2O column at 16 samples and fewer.
#
# How it was run: on a copy of the 2-iteration run directory, one sample count at a time
# (a resumed run goes on from its last iteration; every random draw of iteration k is
# seeded by (seed, M, k), so this is the path a fresh 6-iteration run takes):
#   cp -a runs/train_franka_reacher_l2o_slow runs/train_franka_reacher_l2o_6it
#   l2o --threads 1 train franka_reacher_l2o_6it --resume 'train.learner_samples=[8]'   (then 4, 16, 2, 32)
# M = 64 keeps its 2-iteration learner (100 % already; the copied M64/ is listed in
# learned.yaml as it is). Each added iteration cost 150-250 s on one core of the 2-core VM.
# Measured: README, "Franka Reacher, learned optimizer".
include: franka_reacher_l2o_slow.yaml
train:
  learner_samples: [8, 4, 16, 2, 32]
  iterations: 6
eval:
  methods:
    mppi: {}
    l2o: {tuned: runs/train_franka_reacher_l2o_6it/learned.yaml, samples: [64, 32, 16, 8, 4, 2]}
