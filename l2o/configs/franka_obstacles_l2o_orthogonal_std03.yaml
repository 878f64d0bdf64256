# Beyond the paper (session 14): franka_obstacles_l2o_orthogonal.yaml's recipe (the learned
# correction kept orthogonal to MPPI's step, behaviour cloning on one CPU bootstrap of 64
# expert episodes, width 1024) at M = 128 and 256.
#
# Why a second config: the learner reads a prefix of the expert's sample set, so its base
# (the untrained rule) is MPPI at the expert's noise std. Tuned MPPI uses noise std 0.03 at
# 128-512 samples and 0.02 at 16-64 (tuned/franka_obstacles.yaml), so each range needs its
# own bootstrap for the untrained learner to *be* tuned MPPI (here: std 0.03, temperature
# 0.01, the tuned values at 128 and, untuned, at 256). At 512 the learner would read exactly
# the expert's candidates, where MPPI is the expert and the correction has nothing to learn,
# so 512 is not trained.
#
# STATUS (2026-12-14, session 14; the same data and training as this config, run as one
# bootstrap and one copy per M and seed): NOT above tuned MPPI. On the 150 test episodes,
# CPU: 128 samples 60.00 / 58.00 / 59.33 % in training seeds 0 / 1 / 2 vs MPPI 60.00;
# 256 samples 62.00 / 60.67 % in seeds 0 / 1 vs MPPI 63.33 (none beyond chance). The
# correction adds little to MPPI's step here (step gain 1.13x / 1.04x MPPI's, against
# 1.4-2.0x at 16-64). README, "Five training seeds, seed selection on validation, and
# the recipe at 128 / 256 samples". At the paper's scale on a GPU the same rule IS above
# MPPI at 128 and at or above it at 256 (session 15): franka_obstacles_l2o_orthogonal_gpu.yaml.
# Session 15 also ran this config at M = 512 ('train.learner_samples=[512]'). The learner
# there reads the expert's own candidates, its target is zero, and it stays MPPI.
#
#   l2o --threads 1 train franka_obstacles_l2o_orthogonal_std03       # ~11 min bootstrap + ~2-6 min per M, one core
#   l2o --threads 1 eval franka_obstacles_l2o_orthogonal_std03 eval.episodes=150
include: franka_obstacles_l2o_orthogonal.yaml
train:
  learner_samples: [128, 256]
  expert:
    controller: {noise_std: 0.03}
eval:
  samples: [256, 128]
  methods:
    mppi: {}
    l2o: {tuned: runs/train_franka_obstacles_l2o_orthogonal_std03/learned.yaml, samples: [256, 128]}
