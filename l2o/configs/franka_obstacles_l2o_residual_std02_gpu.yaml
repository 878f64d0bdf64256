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
# STATUS (2026-12-13): not yet trained (session 9's device calls were taken back or got
# no machine).
#
# Run on the device machine (each iteration also runs the 100 selection episodes):
#   CONFIG=franka_obstacles_l2o_residual_std02_gpu PER_ITERATION=45 EVAL_EPISODES=150 \
#     bash tools/device_obstacles_gpu.sh start 570 32:3,64:3 0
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
