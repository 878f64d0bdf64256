# Beyond the paper (session 10): Franka Reacher with the learned correction of MPPI's step
# (`learned_residual`, mu = M-sample MPPI's weighted mean at temperature 0.01 + the
# network's correction, zero before training) instead of the paper's gated network, on
# franka_reacher_l2o_slow.yaml's schedule taken to 6 DAgger iterations
# (franka_reacher_l2o_6it.yaml's count), keeping the iteration that solves the most of 30
# validation episodes in closed loop; the untrained network (M-sample MPPI at the
# expert's noise std 0.03 / temperature 0.01) is a candidate too (select_start).
#
# Measured (README, "A learned correction of MPPI's step on Franka Reacher (session 10)";
# one CPU core per M, 2-core VM, 2026-12-14), on test episodes 0-29 (Table 1's) at
# M = 32 / 16 / 8 / 4 / 2: 100.00 (the kept rule is the untrained start, MPPI at 0.03 /
# 0.01) / 100.00 / 90.00 / 53.33 / 6.67 % (the paper's L2O 100 / 100 / 80 / 63.33 /
# 16.67); on 0-149: 100.00 / 98.67 / 88.67 / 53.33 / 6.00 % against tuned MPPI's 98.67 /
# 52.00 / 7.33 / 3.33 / 0.00. At 4 the paper's gated network on this schedule and
# selection solves 40.00 % of 0-149 (p 0.022 against the correction). Trained one M per
# command, each in its own run directory, e.g.
#   l2o --threads 1 train franka_reacher_l2o_residual 'train.learner_samples=[4]' \
#     --run-dir runs/train_reacher_m4_resid
# (the session ran the same overrides on franka_reacher_l2o_slow; this file holds them).
include: franka_reacher_l2o_slow.yaml
train:
  learner_samples: [4, 16, 8, 32, 2]
  iterations: 6
  learner: {name: learned_residual, hidden: 2048, dropout: 0.1, cost_norm: minmax, temperature: 0.01}
  select: success
  select_episodes: 30
  select_start: true
eval:
  methods:
    mppi: {}
    l2o: {tuned: runs/train_franka_reacher_l2o_residual/learned.yaml, samples: [32, 16, 8, 4, 2]}
