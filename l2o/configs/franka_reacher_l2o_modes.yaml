# Beyond the paper (session 11): franka_reacher_l2o_residual.yaml's learned correction of
# MPPI's step with K = 4 proposals trained winner-takes-all (`learned_residual` with
# `modes: 4`): the rule acts on its best-scored proposal (l2o/updates/learned.py; why:
# README, "Why the correction costs success at 32 samples"). Everything else is the
# one-proposal learner's: franka_reacher_l2o_slow.yaml's schedule taken to 6 DAgger
# iterations, kept by closed-loop success on 30 validation episodes, the untrained start
# (MPPI at the expert's noise std 0.03 / temperature 0.01) a candidate too.
#
# How it was run (2026-12-14, 2-core VM, one core and one M per command, each on a copy
# of the same bootstrap, runs/train_reacher_m4_resid/bootstrap, which this file's own
# schedule reproduces):
#   l2o --threads 1 train franka_reacher_l2o_slow --resume 'train.learner_samples=[M]' \
#     train.iterations=6 train.select=success train.select_episodes=30 train.select_start=true \
#     train.learner.name=learned_residual train.learner.temperature=0.01 train.learner.modes=4 \
#     --run-dir runs/train_reacher_mM_modes
# which is this file's schedule; `l2o train franka_reacher_l2o_modes` runs every M in one
# run directory.
# OUTCOME (measured, README "Four proposals on Franka Reacher (session 11)"), training
# seed 0: on the 30 test episodes of Table 1 93.33 / 93.33 / 76.67 / 70.00 % at 16 / 8 /
# 4 / 2 samples (the paper's L2O 100 / 80 / 63.33 / 16.67; one proposal 100 / 90 / 53.33
# / 6.67); on 150 test episodes 97.33 / 96.00 / 78.00 / 62.00 % (one proposal 98.67 /
# 88.67 / 53.33 / 6.00). SEED-DEPENDENT at 4: training seeds 1 / 2 scored 43.33 / 73.33 %
# (30) and 50.00 / 82.00 % (150; seed 1 level with one proposal). At 2, 10 iterations:
# 82.67 % on 150. Session 12, training seed 1: at 8 93.33 % (30) / 93.33 % (150); at 2
# with 10 iterations 93.33 % (30) / 87.33 % (150).
include: franka_reacher_l2o_residual.yaml
train:
  learner: {name: learned_residual, hidden: 2048, dropout: 0.1, cost_norm: minmax, temperature: 0.01, modes: 4}
eval:
  methods:
    mppi: {}
    l2o: {tuned: runs/train_franka_reacher_l2o_modes/learned.yaml, samples: [32, 16, 8, 4, 2]}
