# Beyond the paper (session 11): franka_obstacles_l2o_residual_std02_gpu.yaml's learned
# correction of MPPI's step with K = 4 proposals, trained winner-takes-all
# (`learned_residual` with `modes: 4`): the rule acts on its best-scored proposal.
#
# Why: at 32 and 64 samples every DAgger iteration of the one-proposal correction scored
# 7-8 points below its untrained start (M-sample MPPI) in closed loop, though its
# imitation loss improved, and it failed by stopping short of the goal behind the
# spheres. The expert (MPPI with 512 samples, temperature 0.01 on raw costs) takes nearly
# its single best candidate, which M of its 514 costs hardly predict
# (tools/imitation_probe.py), so a squared-error fit learns the average of the expert's
# possible choices: around a sphere, left and right average to straight on. K proposals
# trained winner-takes-all can each keep one choice, and the scores pick one to commit to.
# Probe on one CPU core (16 bootstrap episodes of this expert, behaviour cloning at
# M = 32, width 256; README session 11): closed-loop success on 50 validation episodes
# 46 % for one proposal, 52 % for four, 52 % for the untrained start.
#
# OUTCOME (2026-12-14, H100, README "Why the correction costs success at 32 samples"):
# at M = 32 the DAgger iterations 0-4 solved 32, 34, 41, 43, 39 % of the 100 validation
# episodes against 49 % for the untrained start (the one-proposal correction: 24-44 %),
# so `select_start` kept the start, MPPI at temperature 0.01: 52.00 % on 150 test
# episodes, as tuned MPPI (5 / 5 discordant). Winner-takes-all does not close the gap;
# M = 64 was not run (device time).
#
# Everything else is the std-0.02 learner's (expert and learner samples at tuned MPPI's
# noise std 0.02, width 4096, lr 1e-4, 512 bootstrap episodes, 128 rollouts per
# iteration); kept by closed-loop success on 100 validation episodes, the untrained start
# (M-sample MPPI) included.
#
# Run on the device machine (after the `.devwarp/p1` call; tools/device_obstacles_gpu.sh's
# header):
#   CONFIG=franka_obstacles_l2o_modes_gpu PER_ITERATION=45 EVAL_EPISODES=150 \
#     bash tools/device_obstacles_gpu.sh start 560 32:4 32
#   CONFIG=franka_obstacles_l2o_modes_gpu PER_ITERATION=47 EVAL_EPISODES=150 \
#     bash tools/device_obstacles_gpu.sh more 560 64:4 64
include: franka_obstacles_l2o_residual_std02_gpu.yaml
train:
  learner: {name: learned_residual, hidden: 4096, dropout: 0.1, temperature: 0.01, modes: 4}
  select: success
  select_episodes: 100
  select_start: true
eval:
  methods:
    mppi: {}
    l2o: {tuned: runs/train_franka_obstacles_l2o_modes_gpu/learned.yaml, samples: [32]}
