# Beyond the paper (session 9): franka_obstacles_l2o_residual_gpu.yaml's learned correction
# of MPPI's step, on the sampling noise that tuned MPPI uses at 16, 32 and 64 samples.
#
# Why: the learner reads a prefix of the expert's sample set, so its candidates have the
# expert's noise std (0.03, tuned MPPI's value at 128-512 samples), and the untrained
# correction is MPPI at noise std 0.03 / temperature 0.01. At 16-64 samples tuned MPPI
# uses noise std 0.02 (tuned/franka_obstacles.yaml; on its 30 validation episodes at 64
# samples 56.67 % against 50.00 % for std 0.03, at 32 46.67-50.00 against 40.00-43.33 %),
# so at those counts the residual learner started from a weaker MPPI than the one it is
# compared with, and on 150 test episodes it stayed 4-5 points below tuned MPPI at 32 and
# 64 (README, session 8). Here the expert (512 samples) and with it every learner sample
# at noise std 0.02: the untrained learner at M = 16 and 64 *is* tuned MPPI (std 0.02,
# temperature 0.01), at 32 tuned MPPI but for its temperature (0.03 tuned, 0.01 here).
# 128 and above keep franka_obstacles_l2o_residual_gpu.yaml, whose base is tuned there.
# (The std is the validation tuning's choice; the test split only explained it afterwards:
# on 150 test episodes, CPU, MPPI at std 0.03 / temperature 0.01 solves 49.33 % at 32
# samples against 52.67 % for std 0.02 at either temperature, and the std-0.03 learner
# 48.67 %; README, "Where the shortfall at 32 and 64 samples comes from".)
#
# STATUS (2026-12-14, session 10): trained on an H100 for M = 32 (8 DAgger iterations,
# kept iteration 8) and 64 (3 iterations, kept iteration 2); on 150 test episodes it does
# NOT reach tuned MPPI: 50.00 vs 52.00 % at 32 (9 / 12 discordant, p 0.66), 49.33 vs
# 54.67 % at 64 (10 / 18, p 0.19), same GPU. On the 100 selection episodes every
# iteration scored below its untrained start, MPPI (44 vs 51 % at 32, 52 vs 60 % at 64;
# MPPI scored on the CPU): the correction, not the base, is what costs closed-loop
# success here (README, "Noise std 0.02 for the learner (session 10)");
# train.select_start would keep the start then.
#
# Run on the device machine (each iteration also runs the 100 selection episodes), as in
# session 10 (after the `.devwarp/p1` call; tools/device_obstacles_gpu.sh's header):
#   CONFIG=franka_obstacles_l2o_residual_std02_gpu PER_ITERATION=45 EVAL_EPISODES=150 \
#     bash tools/device_obstacles_gpu.sh start 540 32:3 0        (then `more 390 32:8 0`
#     and, with PER_ITERATION=47, `more 285 64:3 0` on the warm machine)
include: franka_obstacles_l2o_residual_gpu.yaml
train:
  expert:
    controller: {noise_std: 0.02}
  # Keep the iteration that solves the most of 100 validation-seed episodes in closed loop
  # (at 64 samples the std-0.03 learner's kept network was better than its base by the
  # imitation loss, 0.1404 -> 0.0874, and 3.33 points worse in closed loop).
  select: success
  select_episodes: 100
eval:
  methods:
    mppi: {}
    l2o: {tuned: runs/train_franka_obstacles_l2o_residual_std02_gpu/learned.yaml, samples: [16]}
