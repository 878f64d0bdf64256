# Follow-up to franka_reacher_l2o.yaml (2026-12-13): the same DAgger run with a 10x lower
# learning rate and 6x more Adam steps per iteration, for M = 16, 8, 4 and 32.
#
# Why: with lr 1e-3 the 2048-wide learners of franka_reacher_l2o.yaml collapsed within
# the first few hundred steps to "no update" and stayed there: their validation loss equals, to
# 7 digits (0.1217559), that of "no update" (the shifted mean returned unchanged), and
# no later DAgger iteration improved on it; at test time they never moved the arm (0 %).
# The expert's per-step update (64 samples, temperature 0.01: close to "take the cheapest
# of 66 candidates") is mostly the choice among samples the learner cannot see, so in
# mean squared error "no update" is hard to beat: even MPPI run on the learner's own
# candidates scores worse than it (0.127-0.140 for temperatures 1-0.01, vs 0.122, at
# M = 8 on the validation rows).
# At lr 1e-4 the network's validation loss kept falling below that level in a probe
# (0.1219 -> 0.1206 in 240 steps at M = 8), with the gates closing only slowly.
#
# Measured (2026-12-13, 2-core VM shared with other jobs, torch 2.13.0+cpu, 1 thread):
# training 1478 s for M = 16 and 8, then (--resume, each count added to the list in
# turn) 506 s for M = 4 and 656 s for M = 32, plus the reused 75 s bootstrap: 2715 s in
# all; best validation loss 0.079 / 0.080 / 0.093 / 0.100 (M = 32 / 16 / 8 / 4; no
# update scores 0.122 on the bootstrap validation rows). Test episodes (seed 1100, 30
# each), `l2o eval franka_reacher_l2o_slow`: L2O 96.67 / 86.67 / 50.00 / 33.33 % at
# 32 / 16 / 8 / 4 samples (tuned MPPI 96.67 / 46.67 / 0 / 6.67 %; the paper's L2O:
# 100 / 100 / 80 / 63.33 %). M = 2 added later (--resume, 549 s; 07:42 UTC eval):
# 6.67 % (MPPI 0 %, paper L2O 16.67 %). M = 64 added last (--resume, 607 s; 09:00 UTC
# eval): 100 % (MPPI 100 %).
#
# Reuses the bootstrap of franka_reacher_l2o (same expert): copy
# runs/train_franka_reacher_l2o/bootstrap into the run directory and pass --resume (a
# fresh `l2o train franka_reacher_l2o_slow` collects the same bootstrap itself, ~75 s).
include: franka_reacher_l2o.yaml
train:
  learner_samples: [16, 8, 4, 32, 2, 64]
  lr: 1.0e-4
  iterations: 2
  max_steps: 1200
eval:
  methods:
    mppi: {}
    l2o: {tuned: runs/train_franka_reacher_l2o_slow/learned.yaml, samples: [64, 32, 16, 8, 4, 2]}
