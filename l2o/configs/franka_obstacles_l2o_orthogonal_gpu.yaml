# Beyond the paper (session 15): the learned correction kept orthogonal to MPPI's step
# (franka_obstacles_l2o_orthogonal.yaml's rule) at the paper's scale on a CUDA machine, for
# M = 128 and 256: franka_obstacles_l2o_residual_gpu.yaml (512-sample expert at noise std
# 0.03 / temperature 0.01, tuned MPPI's values at 128-512, so the untrained learner *is*
# tuned MPPI; 512 bootstrap episodes, width 4096, lr 1e-4, DAgger iterations of 128
# rollouts) with `correction: orthogonal` and closed-loop selection: every iteration, and
# the untrained start, solves the first 100 validation episodes at M samples, and the one
# that solves the most is kept (the start unless an iteration solves strictly more).
# At 16-64 samples the same rule runs on franka_obstacles_l2o_residual_std02_gpu.yaml
# (expert std 0.02, tuned MPPI's value there) with `train.learner.correction=orthogonal`
# (session 13; README, "A correction that cannot shorten MPPI's step").
#
# STATUS (2026-12-14, session 15, measured on an NVIDIA H200; README "The orthogonal
# correction at the paper's scale at 128 and 256 samples (session 15)"): ABOVE tuned MPPI
# at 128 in both training seeds, at or above it at 256. On the 150 test episodes, tuned
# MPPI run in the same eval on the same GPU:
#   128: seed 0 62.67 % (kept iteration 1; 8 / 1 discordant, McNemar p 0.039), seed 1
#        61.33 % (iteration 2; 9 / 4, p 0.27) vs MPPI 58.00 %;
#   256: seed 0 64.67 % (iteration 0; 5 / 2, p 0.45), seed 1 62.67 % (kept the untrained
#        start, 1 / 1) vs MPPI 62.67 %.
# On Table 1's 30 episodes (the first 30): 80.00 / 76.67 % at 128 (MPPI 70.00, paper's
# L2O 76.67) and 80.00 / 76.67 % at 256 (MPPI 76.67, paper's L2O 80.00).
#
# Run on the device machine (tools/device_obstacles_gpu.sh's header has the two calls that
# carry warp and the wheels; each iteration also runs the 100 selection episodes):
#   CONFIG=franka_obstacles_l2o_orthogonal_gpu PER_ITERATION=55 EVAL_EPISODES=150 \
#     bash tools/device_obstacles_gpu.sh start 560 128:3 0     (bootstrap 86 s, M=128 263 s)
#   CONFIG=franka_obstacles_l2o_orthogonal_gpu PER_ITERATION=60 EVAL_EPISODES=150 \
#     bash tools/device_obstacles_gpu.sh more 480 256:3 0      (M=256 179 s)
include: franka_obstacles_l2o_residual_gpu.yaml
train:
  learner_samples: [128, 256]
  learner: {name: learned_residual, hidden: 4096, dropout: 0.1, temperature: 0.01, correction: orthogonal}
  select: success
  select_episodes: 100
  select_start: true
eval:
  samples: [256, 128]
  methods:
    mppi: {}
    l2o: {tuned: runs/train_franka_obstacles_l2o_orthogonal_gpu/learned.yaml, samples: [256, 128]}
