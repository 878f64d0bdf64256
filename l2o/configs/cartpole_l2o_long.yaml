# Learned optimizer for Cartpole, the longer schedule: cartpole_l2o.yaml (same 256-sample
# expert, bootstrap, 10 DAgger iterations x 32 rollouts, network) with 2000 instead of 1200
# Adam steps per iteration: over the default's 15-minute budget on 2 CPU cores. Measured
# for M = 2 alone (2026-12-13, --threads 1, 2-core VM at load average 3-4): 601 s, and
# 96.67 % on the 30 validation episodes (the default's M = 2: 70 %); M = 8 and 4 not run.
# Run:  l2o train cartpole_l2o_long   then   l2o eval cartpole_l2o_long
include: cartpole_l2o.yaml
train:
  max_steps: 2000
eval:
  methods:
    mppi: {}
    l2o: {tuned: runs/train_cartpole_l2o_long/learned.yaml}
