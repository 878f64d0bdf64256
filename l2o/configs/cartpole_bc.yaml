# Behaviour-cloning contrast to cartpole_l2o.yaml: the same expert (MPPI, 256 samples,
# noise std 2, temperature 0.03), network and training budget per fit, but expert-only
# data -- as many episodes as the DAgger run collects in all (192 bootstrap + 10 x 32 =
# 512), fitted once with the same total Adam steps (11 x 1200).
# The paper reports this fails from covariate shift.  l2o train cartpole_bc
include: cartpole.yaml
train:
  name: bc
  learner_samples: [8, 4, 2]
  expert_samples: 256
  expert: {controller: {noise_std: 2.0}, update: {temperature: 0.03}}
  bootstrap_episodes: 512
  val_fraction: 0.047
  rollout_batch: 96
  epochs: 400
  max_steps: 13200
  batch_size: 256
  lr: 1.0e-3
  learner: {name: learned, hidden: 512, dropout: 0.1, cost_norm: minmax}
