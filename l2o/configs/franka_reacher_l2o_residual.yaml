# Beyond the paper (session 10): Franka Reacher with the learned correction of MPPI's step
# (`learned_residual`, mu = M-sample MPPI's weighted mean at temperature 0.01 + the
# network's correction, zero before training) instead of the paper's gated network, on
# franka_reacher_l2o_slow.yaml's schedule taken to 6 DAgger iterations
# (franka_reacher_l2o_6it.yaml's count), keeping the iteration that solves the most of 30
# validation episodes in closed loop; the untrained network (M-sample MPPI at the
# expert's noise std 0.03 / temperature 0.01) is a candidate too (select_start).
#
# Measured (README, "A learned correction of MPPI's step on Franka Reacher (session 10)";
# one CPU core per M, 2-core VM, 2026-12-14): at M = 4 the kept network (iteration 4,
# 53.3 % of the validation episodes) solves 53.33 % of test episodes 0-29 (Table 1's;
# the gated network with 6 iterations 36.67 %, the paper 63.33 %) and 53.33 % of 0-149
# (the gated network on this schedule with the same selection: 40.00 %, p 0.022; tuned
# MPPI 3.33 %). Trained one M per command, each in its own run directory, e.g.
#   l2o --threads 1 train franka_reacher_l2o_residual 'train.learner_samples=[4]' \
#     --run-dir runs/train_reacher_m4_resid
# (the session ran the same overrides on franka_reacher_l2o_slow; this file holds them).
include: franka_reacher_l2o_slow.yaml
train:
  learner_samples: [4, 16, 8]
  iterations: 6
  learner: {name: learned_residual, hidden: 2048, dropout: 0.1, cost_norm: minmax, temperature: 0.01}
  select: success
  select_episodes: 30
  select_start: true
eval:
  methods:
    mppi: {}
    l2o: {tuned: runs/train_franka_reacher_l2o_residual/learned.yaml, samples: [4, 16, 8]}
