# Beyond the paper (session 13): the learned correction of MPPI's step kept orthogonal to
# that step (learned_residual, correction: orthogonal), trained by behaviour cloning on
# one CPU bootstrap for M = 16, 32 and 64.
#
# Why: a squared-error fit of the free correction, from costs that predict the 512-sample
# expert's step only in part, learns to shorten MPPI's own step; at 32 and 64 samples the
# corrected rule then took less of the expert's step than MPPI alone and lost to it in
# closed loop (README, session 12). The orthogonal correction always takes all of MPPI's
# step (here: tuned MPPI's noise std 0.02, temperature 0.01) and adds a sideways part.
#
# STATUS (2026-12-14, session 13; the same data and training as this config, run as one
# bootstrap and one copy per M): on the 150 test episodes, CPU, 35.33 % at 16 (tuned MPPI
# 22.67, p 0.003), 52.67 % at 32 (MPPI 52.67, 8 / 8 discordant), 54.00 % at 64 (MPPI
# 56.00, p 0.63; on 300 test episodes 55.67 vs 55.33, 15 / 14 discordant; at 32 on 300:
# 54.00 vs 49.67, p 0.06). Training seeds 1 / 2 (train.seed): 300 episodes 59.33 / 56.33 % at
# 64, 56.00 / 57.33 % at 32 (p 0.003 / 6e-4); 150 episodes 37.33 / 18.67 % at 16 (seed 2
# below MPPI, 15 collisions). At the paper's scale on an H100 (franka_obstacles_l2o_residual_std02_gpu
# with train.learner.correction=orthogonal: 512 bootstrap episodes, width 4096, DAgger):
# 150 test episodes 56.67 / 58.00 / 29.33 % at 64 / 32 / 16 vs MPPI 54.67 / 52.00 / 21.33.
# Twice the bootstrap, four proposals or two DAgger iterations did not lift 64 on the
# validation episodes (README, "A correction that cannot shorten MPPI's step").
# Session 14, seeds 3 / 4: 59.67 / 57.33 % at 64, 54.33 / 54.33 % at 32 (300 episodes),
# 34.67 / 33.33 % at 16 (150); over the five seeds 57.67 / 55.20 / 31.87 % at 64 / 32 / 16,
# every seed above MPPI at 32 and 64, four of five at 16. Seed 2's weak 16-sample learner
# is also the worst on the 100 validation episodes (9 % vs 18-32 %, MPPI 21 %), so keep
# the validation-best of a few seeds (`l2o eval ... eval.split=validation`; README,
# "Five training seeds"). 128 / 256: franka_obstacles_l2o_orthogonal_std03.yaml.
#
#   l2o --threads 1 train franka_obstacles_l2o_orthogonal          # ~15 min bootstrap + ~3 min per M, one core
#   l2o --threads 1 eval franka_obstacles_l2o_orthogonal --samples 64,32,16 eval.episodes=150
include: franka_obstacles_l2o.yaml
train:
  learner_samples: [16, 32, 64]
  expert:
    controller: {noise_std: 0.02}
  val_fraction: 0.25
  rollout_batch: 16
  iterations: 0
  learner: {name: learned_residual, hidden: 1024, dropout: 0.1, temperature: 0.01, correction: orthogonal}
eval:
  samples: [64, 32, 16]
  methods:
    mppi: {}
    l2o: {tuned: runs/train_franka_obstacles_l2o_orthogonal/learned.yaml, samples: [64, 32, 16]}
