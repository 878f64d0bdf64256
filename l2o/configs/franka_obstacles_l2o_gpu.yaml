# Learned optimizer for Franka Obstacles on a CUDA machine (issue 5): the network, expert
# and learning rate of franka_obstacles_l2o.yaml (MPPI expert with 512 samples, width 4096,
# lr 1e-4) with the paper's DAgger iterations instead of the one-core cut: 128 rollouts
# per iteration, beta 0.8^k, and 8x the one-core bootstrap. The expert, the plant's
# contact checks and the learner run where `device` says; the MuJoCo plant and FCL run on
# the CPU (they are the per-step cost that remains).
# Run:  l2o train franka_obstacles_l2o_gpu   then   l2o eval franka_obstacles_l2o_gpu
#       (tools/device_obstacles_gpu.sh runs both on the `device` tool's GPU machine)
#
# OUTCOME (2026-12-13, measured, NVIDIA H100, `bash tools/device_obstacles_gpu.sh start 500`):
# bootstrap 89 s, iterations 1-6 of 12 in 24-32 s each (312 s of training; stopped for
# device time and closed after iteration 6). 30 test episodes at M = 16: 33.33 % on the H100
# (tuned MPPI there 26.67 %), 43.33 % on the 2-core CPU (MPPI 30.00 %; the paper's L2O
# 46.67 %); see the README's "Franka Obstacles learner trained on a GPU".
# M = 32 ... 512 (session 6, NVIDIA H200, `bash tools/device_obstacles_gpu.sh start 560
# 32:4,64:3 32` then `... more 465 128:2,256:2,512:2`; one bootstrap of 512 episodes in
# 101 s, then 4 / 3 / 2 / 2 / 2 iterations at M = 32 / 64 / 128 / 256 / 512, 24-36 s each):
# 26.67 / 26.67 / 20.00 / 36.67 / 56.67 % on the 30 test episodes on the H200, tuned MPPI
# there 70.00 / 66.67 / 70.00 / 76.67 / 73.33 %: below MPPI at every one of these counts.
#
# Paper -> here: 1024 bootstrap episodes -> 512 and 20 iterations -> 12 (what fits two or
#   three 10-minute calls of the device tool, iterations first; an interrupted run resumes
#   with --resume after its last finished iteration or bootstrap chunk); 1000 epochs at
#   batch 8 per iteration -> at most 2000 Adam steps at batch 256 (the network and Adam
#   state carry over; the validation-best network is kept).
include: franka_obstacles_l2o.yaml
device: cuda
train:
  learner_samples: [16]
  bootstrap_episodes: 512
  val_fraction: 0.0625
  rollout_batch: 128
  iterations: 12
  rollouts: 128
  beta: 0.8
  max_steps: 2000
  batch_size: 256
  progress: false
  rollout_success: false  # the FCL check of 128 paths per iteration is CPU time the GPU waits for
eval:
  samples: [16]
  methods:
    mppi: {}
    l2o: {tuned: runs/train_franka_obstacles_l2o_gpu/learned.yaml, samples: [16]}
