# The 2-sample Cartpole learner with a longer Adam budget: cartpole_l2o.yaml (same
# 256-sample expert, bootstrap, 10 DAgger iterations x 32 rollouts, network) with 2000
# instead of 1200 Adam steps per iteration, for M = 2 only. Each M is its own network, so
# this is a per-M training budget, as MPPI is tuned per N. Chosen on the 30 validation
# episodes: M = 2 reaches 96.67 % with 2000 steps, 70 % with the default's 1200 (M = 8
# and 4 already reach 100 % with the default and were not rerun).
# Measured 2026-12-13: 742 s (`l2o --threads 2 train cartpole_l2o_long`, 2-core VM, a CI
# run sharing the cores for the first 9 minutes).
# Run (after `l2o train cartpole_l2o`, whose M = 8 and 4 learners the eval also reads):
#   l2o train cartpole_l2o_long
#   l2o eval cartpole_l2o_long --methods mppi,l2o,l2o_long
include: cartpole_l2o.yaml
train:
  learner_samples: [2]
  max_steps: 2000
eval:
  methods:
    mppi: {}
    l2o: {tuned: runs/train_cartpole_l2o/learned.yaml, samples: [8, 4]}
    l2o_long: {tuned: runs/train_cartpole_l2o_long/learned.yaml, samples: [2]}
