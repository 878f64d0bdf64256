# Beyond the paper (session 7): the Franka Obstacles learner as a learned correction of
# MPPI's own step (the `learned_residual` plugin): mu = sum_i w_i U_i + delta_phi, with the
# weights w at the expert's temperature 0.01 and delta_phi's last layer starting at zero,
# so the untrained learner *is* M-sample MPPI (noise std 0.03, temperature 0.01: tuned
# MPPI's values at 128-512 samples) and the validation-best network kept by DAgger is never
# worse than it on the imitation loss. Everything else (expert, width 4096, lr 1e-4, the
# DAgger schedule on a CUDA machine) is franka_obstacles_l2o_gpu.yaml's.
#
# Why: at 128 and 256 samples M-sample MPPI is a good controller (70 / 76.67 % on test) yet
# a poor imitator of the 512-sample expert by the paper's loss (tools/imitation_probe.py:
# MPPI(128) 0.115, keeping the shifted mean 0.094), so a network fitted from scratch learns
# to hedge toward the shifted mean and fails in closed loop (cost input 16.67 / 26.67 %,
# weights input 33.33 / 33.33 %). Starting from MPPI keeps its committed step.
#
# OUTCOME (2026-12-13, measured; README "Beyond the paper: a learned correction of MPPI's
# step"): trained on an H100 in 17 minutes (bootstrap 91 s, 2-4 DAgger iterations per M);
# 30 test episodes at 512 / 256 / 128 / 64 / 32 / 16 samples, on the 2-core CPU: 76.67 /
# 76.67 / 76.67 / 66.67 / 60.00 / 40.00 % (tuned MPPI 73.33 / 76.67 / 70.00 / 63.33 /
# 70.00 / 30.00); on the H100: 73.33 / 76.67 / 83.33 / 56.67 / 66.67 / 43.33 % (MPPI
# there 73.33 / 76.67 / 70.00 / 66.67 / 70.00 / 26.67). At 512 it is MPPI (the expert).
# On 150 test episodes (session 8, H100; README "How much of Table 1 is chance"), 256 /
# 128 / 64 / 32 / 16: 62.67 / 60.00 / 49.33 / 52.00 / 38.00 % vs MPPI 62.67 / 58.00 /
# 54.67 / 52.00 / 21.33 (McNemar p 1.0 / 0.61 / 0.096 / 1.0 / 3.5e-4): above MPPI at 16,
# level at 32-256, below at 64 (the 16 and 256 learners there had 2 and 1 iterations).
#
# Run on the device machine: CONFIG=franka_obstacles_l2o_residual_gpu bash
# tools/device_obstacles_gpu.sh start BUDGET M:K,... (the tool's header has the calls).
include: franka_obstacles_l2o_gpu.yaml
train:
  learner: {name: learned_residual, hidden: 4096, dropout: 0.1, temperature: 0.01}
eval:
  methods:
    mppi: {}
    l2o: {tuned: runs/train_franka_obstacles_l2o_residual_gpu/learned.yaml, samples: [16]}
