# Update-rule presets for the Franka Obstacles zoo (docs/rules.md), untuned beyond MPPI's:
#   l2o --threads 1 bench rules franka_obstacles \
#     --presets experiments/configs/rules/franka_obstacles.yaml \
#     --samples 64,32,16 --episodes 30 --out results/rules/franka_obstacles
# Every rule runs with franka_obstacles' controller and sampler
# (l2o/configs/franka_obstacles.yaml) and, per N, the noise_std `l2o tune franka_obstacles`
# chose for MPPI there on the validation seed (l2o/configs/tuned/franka_obstacles.yaml), so
# at each N every rule sees the same sample sets. How each rule's parameters were chosen:
# * MPPI: its tuned per-N temperature (only the update entries of the tuned file are used).
# * The rules built on MPPI's weights (mppi_cov, covo, stein, smooth_mppi) have MPPI's
#   temperature and cost normalisation: they take MPPI's tuned temperature per N; their own
#   parameters are the rules' defaults.
# * DIAL-MPC keeps its defaults: its temperature acts on std-normalised costs, not on the
#   raw costs MPPI's tuned temperature was chosen for.
# * CEM keeps its defaults (no parameter in common with MPPI's update); predictive
#   sampling has no parameters.
shared:
  128: {controller: {noise_std: 0.03}}
  64: {controller: {noise_std: 0.02}}
  32: {controller: {noise_std: 0.02}}
  16: {controller: {noise_std: 0.02}}
rules:
  mppi: {tuned: ../../../l2o/configs/tuned/franka_obstacles.yaml}
  cem: {}
  predictive_sampling: {}
  mppi_cov: {tuned: ../../../l2o/configs/tuned/franka_obstacles.yaml}
  covo: {tuned: ../../../l2o/configs/tuned/franka_obstacles.yaml}
  dial: {}
  stein: {tuned: ../../../l2o/configs/tuned/franka_obstacles.yaml}
  smooth_mppi: {tuned: ../../../l2o/configs/tuned/franka_obstacles.yaml}
