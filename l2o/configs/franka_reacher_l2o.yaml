# Learned optimizer for Franka Reacher (L2O-MPC), compute-matched for a 2-core CPU shared
# with other jobs: trains the learners for 16, 8 and 4 samples in about an hour there.
# Run:  l2o train franka_reacher_l2o   then   l2o eval franka_reacher_l2o
#
# OUTCOME (2026-12-13, measured): with lr 1e-3 this schedule FAILS. The learners (M = 16
# and 8 trained; M = 4 stopped) collapsed at once to returning the shifted mean unchanged
# (validation loss 0.1217559, exactly that of "no update"; gates closed), no DAgger
# iteration improved on it, and on the 30 test episodes they never moved the arm (0 %,
# path length 0). During
# DAgger the rollouts still "succeeded" (97-100 %) because the expert's steps (beta_k of
# them) moved the mean and the learner kept it. franka_reacher_l2o_slow.yaml (lr 1e-4,
# more steps) is the follow-up; see there for its numbers.
#
# As in the paper: expert = MPPI with 64 samples (its parameters pinned here, the tuned
# N = 64 values of tuned/franka_reacher.yaml as of 2026-12-13 02:39 UTC: noise std 0.03,
# temperature 0.01, so training does not depend on later re-tuning of that file); learner
# = the gated update over the whole horizon, 2 hidden layers of width 2048, ReLU, dropout
# 0.1, Adam lr 1e-3; DAgger with the expert always labelling, one shared sample set (the
# learner reads the costs of the first M of the expert's 64 scrambled-Halton spline
# samples plus the shifted-mean and previous-best candidates, exactly what its own
# M-sample controller evaluates at test time).
#
# Compute matching (paper -> here), and why:
#   learner_samples 64/32/16/8/4/2 -> 16, 8, 4: one 2048-wide network costs ~0.3-0.9 s
#     per Adam step at batch 128-256 on one (shared) core, so only three learners fit in
#     the hour; 16, 8 and 4 are the counts where tuned MPPI falls short (40 / 0 / 6.67 %
#     on the test episodes) and the paper's learner does not (100 / 80 / 63.33 %).
#   bootstrap 1024 episodes -> 96 (84 train + 12 held-out validation, 500 steps each =
#     48k rows), shared by all three M; ~1 minute of expert rollouts.
#   20 iterations x 128 rollouts, beta 0.8^k -> 3 x 32, beta 0.5^k: the learner acts in
#     88 % of the steps of the last iteration (0.5^3 = 0.125; the paper ends at 0.8^20 =
#     0.01).
#   1000 epochs at batch 8 -> at most 200 Adam steps at batch 128 per iteration (the
#     network and Adam state carry over, so a learner gets ~800 steps in all, about 2.4
#     passes over the bootstrap rows); the validation-best network is kept, as in the paper.
#   The shipped run (2026-12-13) was launched with 4 iterations and 400 steps; iteration 0
#     of M = 16 took 439 s (the core was shared five ways, ~0.4 of a core for this job),
#     so it was stopped and resumed (--resume) with the values below: M = 16's iteration 0
#     had 400 steps, everything after it 200.
#   cost input: each step's costs min-max scaled to [0, 1] plus the log lowest cost
#     (cost_norm: minmax, as cartpole_l2o.yaml), instead of the paper's dataset
#     standardisation: the goal cost falls by orders of magnitude as the arm arrives.
#   validation: aggregate -- the last 12.5 % of every DAgger iteration's episodes are held
#     out too, so the best-by-validation network is chosen on the learner's own states.
#   The learner also reads the previous-best candidate's control sequence (the trainer's
#     automatic sequence_inputs = 1): that candidate is not a function of the mean.
include: franka_reacher.yaml
train:
  name: dagger
  learner_samples: [16, 8, 4]
  expert_samples: 64
  expert:
    controller: {noise_std: 0.03}
    update: {name: mppi, temperature: 0.01}
  bootstrap_episodes: 96
  val_fraction: 0.125
  rollout_batch: 96
  iterations: 3
  rollouts: 32
  beta: 0.5
  mixing: step
  validation: aggregate
  epochs: 20
  max_steps: 200
  batch_size: 128
  lr: 1.0e-3
  learner: {name: learned, hidden: 2048, dropout: 0.1, cost_norm: minmax}
# The comparison (after the training): tuned MPPI at every count, the learners at theirs.
# Each learner runs under the expert's controller and sampler settings (written by the
# trainer into learned.yaml).
eval:
  samples: [64, 32, 16, 8, 4, 2]
  episodes: 30
  methods:
    mppi: {}  # the shipped tuned parameters (eval.tuned of franka_reacher.yaml)
    l2o: {tuned: runs/train_franka_reacher_l2o/learned.yaml, samples: [16, 8, 4]}
