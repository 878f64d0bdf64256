# Learned optimizer for Cartpole (L2O-MPC), compute-matched default: trains the learners
# for 8, 4 and 2 samples on 2 CPU cores in about 15 minutes (the paper's schedule is
# cartpole_l2o_paper.yaml). Run:  l2o train cartpole_l2o   then   l2o eval cartpole_l2o
#
# The expert is the tuned MPPI of cartpole.yaml at its 8 samples (the paper's expert for
# Cartpole also had 8); the learners see the first M of the expert's 8 Halton-spline
# samples plus the shifted-mean and previous-best candidates, exactly what their own
# M-sample controller evaluates at test time.
#
# Compute matching (paper -> here), and why:
#   bootstrap 1024 episodes -> 192: one shared bootstrap for all three M; 168 train + 24
#     held-out validation episodes (val_fraction 0.125) = 38k rows, plenty for a 60-input MLP.
#   20 iterations x 128 rollouts, beta 0.8^k -> 10 x 32, beta 0.7^k: the schedule still
#     ends with the learner acting in 97 % of the steps (0.7^10 = 0.03; the paper's ends
#     at 0.8^20 = 0.01), which is where the covariate-shift correction happens.
#   1000 epochs at batch 8 -> at most 2000 Adam steps at batch 256 per iteration: batch 8
#     is ~100x slower per row on a CPU; the validation-best network is kept anyway. With
#     600 steps the M = 4 learner was undertrained (30 % on the validation episodes;
#     2000 steps: 66.7 %, tuned MPPI at 4 samples: 73.3 %).
#   hidden 1024 -> 512: a quarter of the FLOPs per step; same depth, dropout and gates.
#   cost input: each step's costs min-max scaled to [0, 1] plus the log lowest cost,
#     instead of the paper's dataset standardisation: Cartpole's total costs span three
#     orders of magnitude between hanging and balancing, so standardised costs of one step
#     were nearly equal; min-max is also what the MPPI expert computes its weights from.
#     It halved the validation loss at M = 4 (0.0126 vs 0.0181, same schedule).
#   validation: aggregate -- the paper validates on held-out expert-only episodes; here the
#     last 12.5 % of every DAgger iteration's episodes are held out as well, so the
#     best-by-validation network is chosen on the states the learner itself visits. With
#     the fixed expert-only set the selected M = 4 network never drove the pole up alone
#     (0 % on the 30 validation episodes); with this it did in 30 % (same budget).
#   The learner also reads the previous-best candidate's control sequence (the trainer's
#     automatic sequence_inputs = 1): with include_best that candidate is not a function
#     of the mean, so its cost alone would not say where it lies.
include: cartpole.yaml
train:
  name: dagger
  learner_samples: [8, 4, 2]
  expert_samples: 8
  bootstrap_episodes: 192
  val_fraction: 0.125
  rollout_batch: 96
  iterations: 10
  rollouts: 32
  beta: 0.7
  mixing: step
  validation: aggregate
  epochs: 20
  max_steps: 2000
  batch_size: 256
  lr: 1.0e-3
  learner: {name: learned, hidden: 512, dropout: 0.1, cost_norm: minmax}
# The comparison table (run from the repository root, after the trainings):
#   l2o tune cartpole            # MPPI re-tuned for every sample count (the baseline)
#   l2o train cartpole_l2o       # DAgger learners for 8, 4, 2 samples
#   l2o train cartpole_bc        # behaviour-cloning learners, same budget
#   l2o eval cartpole_l2o
# Each learner runs under the expert's controller and sampler settings (the distribution
# it was trained on), which the trainer writes into its learned.yaml.
eval:
  samples: [8, 4, 2]
  episodes: 30
  methods:
    mppi: {}  # the shipped tuned parameters (eval.tuned of cartpole.yaml)
    l2o: {tuned: runs/train_cartpole_l2o/learned.yaml}
    bc: {tuned: runs/train_cartpole_bc/learned.yaml}
