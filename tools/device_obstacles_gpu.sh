#!/usr/bin/env bash
# Train and evaluate the Franka Obstacles learner (franka_obstacles_l2o_gpu.yaml) on the
# `device` tool's GPU machine. Two back-to-back calls (the machine stays warm ~30 s between
# calls; /tmp and the ignored runs/ folder survive while it does):
#   1) carry [".devwarp/p1"]:  mkdir -p /tmp/w && cp .devwarp/p1/* /tmp/w/
#   2) carry [".devwarp/p2", ".whl", ".whlmj", "l2o_mpc.egg-info"]:
#        bash tools/device_obstacles_gpu.sh start 570
#      unpacks warp (../shared/device/carry-warp.sh's parts, re-split at 60 MB so that
#      this call also carries the mujoco wheels in .whlmj), installs the wheels, runs the
#      CUDA DAgger test, trains until 150 s before the budget (seconds from the call's
#      start), closes the run at its last finished iteration (a no-op resume with
#      train.iterations=K writes final.pt), evaluates the learner and MPPI at 16 samples on
#      the test and generalisation episodes, plots Figure 3 and packs what comes back
#      under $OUT: results.tar.gz (logs, eval tables, history, plots) and the learner's
#      weights in float16 (final_fp16.pt.part-*; `cat` them together).
#      (or `probe BUDGET` instead: the same set-up, then one bootstrap chunk and one
#      iteration of 128 rollouts, for timings)
#   3) optional, carry ["l2o_mpc.egg-info"]:  bash tools/device_obstacles_gpu.sh more 570
#      resumes the closed run's remaining iterations (a resume with more iterations than a
#      finished run has goes on from its last one), then closes, evaluates
#      and packs as above.
set -uo pipefail
export PYTHONUNBUFFERED=1 MUJOCO_GL=egl
OUT=${OUT:-runs/device}
phase=$1
budget=${2:-570}
begin=$(date +%s)
left() { echo $((budget - ($(date +%s) - begin))); }
run=runs/train_franka_obstacles_l2o_gpu
log=runs/device_obstacles_log.txt
mkdir -p runs "$OUT"
export PYTHONPATH=/tmp/site:/tmp/site2:$PWD
filter='^Module\|^Warp\|Kernel cache\|/root/.cache\|CUDA Toolkit\|Devices:\|"cpu"\|"cuda:0"'
l2o() { python3 -m l2o --threads 8 "$@" 2>&1 | grep -v "$filter"; }

setup() {
  cp .devwarp/p2/* /tmp/w/ && mkdir -p /tmp/site && cat /tmp/w/warp.tar.xz.* | xz -d | tar xf - -C /tmp/site || exit 1
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site2 .whl/*.whl .whlmj/*.whl || exit 1
  {
    date -u +"start %Y-%m-%d %H:%M:%S UTC"
    nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv
    echo "cpu cores: $(nproc)"
    python3 -c "import torch, warp, tensordict, torchrl, mujoco, fcl; print('torch', torch.__version__, 'warp', warp.config.version, 'tensordict', tensordict.__version__, 'torchrl', torchrl.__version__, 'mujoco', mujoco.__version__)" 2>&1 | tail -1
  } 2>&1 | tee "$log"
  timeout 120 python3 -m pytest -q -p no:cacheprovider -m gpu tests/test_dagger.py -x -W ignore::DeprecationWarning 2>&1 \
    | grep -v "$filter" | tail -15 | tee -a "$log"
  [ "${PIPESTATUS[0]}" = 0 ] || { echo "CUDA DAgger test failed: not training" | tee -a "$log"; cp "$log" "$OUT/"; exit 1; }
}

train_until() {  # train (or resume) until 150 s before the budget
  local resume=()
  [ -d "$run" ] && resume=(--resume)
  echo "== train ${resume[*]} ($(date -u +%H:%M:%S) UTC, $(left) s left)" | tee -a "$log"
  timeout -s INT $(($(left) - 150)) python3 -m l2o --threads 8 train franka_obstacles_l2o_gpu "${resume[@]}" 2>&1 \
    | grep -v "$filter" | tee -a "$log"
  if [ ! -f "$run/M16/final.pt" ]; then
    k=$(python3 -c "import torch; print(torch.load('$run/M16/checkpoint.pt', weights_only=False, map_location='cpu')['iteration'])") || { cp "$log" "$OUT/"; exit 1; }
    echo "== closing the run after iteration $k ($(date -u +%H:%M:%S) UTC)" | tee -a "$log"
    l2o train franka_obstacles_l2o_gpu --resume "train.iterations=$k" | tee -a "$log"
  fi
}

evaluate_and_pack() {
  echo "== eval ($(date -u +%H:%M:%S) UTC, $(left) s left)" | tee -a "$log"
  for split in test generalization; do
    timeout 50 python3 -m l2o --threads 8 eval franka_obstacles_l2o_gpu --methods mppi,l2o "eval.split=$split" \
      --out "runs/eval_obst_gpu_$split" --no-progress 2>&1 | grep -v "$filter" | tail -8 | tee -a "$log"
  done
  echo "== paths ($(date -u +%H:%M:%S) UTC, $(left) s left)" | tee -a "$log"
  timeout 30 python3 -m l2o --threads 8 plot paths franka_obstacles_l2o_gpu --methods mppi@512,mppi@16,l2o@16 \
    --episodes 0,1,2 --out runs/paths_obst_gpu.png 2>&1 | grep -v "$filter" | tail -3 | tee -a "$log"
  timeout 20 python3 -m l2o --threads 8 plot paths franka_obstacles_l2o_gpu --methods mppi@512,mppi@16,l2o@16 \
    --episodes 0 --split generalization --out runs/paths_obst_gpu_3obst.png 2>&1 | grep -v "$filter" | tail -3 | tee -a "$log"
  date -u +"done %H:%M:%S UTC" | tee -a "$log"
  tar czf "$OUT/results.tar.gz" "$log" runs/eval_obst_gpu_* runs/paths_obst_gpu* "$run/learned.yaml" \
    "$run/M16/history.json" "$run/M16/loss_curve.png" 2>/dev/null
  python3 -c "
import torch
d = torch.load('$run/M16/final.pt', weights_only=False, map_location='cpu')
d['model'] = {k: v.half() if v.is_floating_point() else v for k, v in d['model'].items()}
torch.save(d, '/tmp/final_fp16.pt')" && split -b 15M /tmp/final_fp16.pt "$OUT/final_fp16.pt.part-"
  ls -la "$OUT"
}

probe() {  # a short timing run: one bootstrap chunk and one DAgger iteration of 128 rollouts
  echo "== probe ($(date -u +%H:%M:%S) UTC, $(left) s left)" | tee -a "$log"
  timeout -s INT $(($(left) - 10)) python3 -m l2o --threads 8 train franka_obstacles_l2o_gpu train.bootstrap_episodes=128 \
    train.val_fraction=0.125 train.iterations=1 --run-dir runs/probe_obst_gpu 2>&1 | grep -v "$filter" | tee -a "$log"
  date -u +"done %H:%M:%S UTC" | tee -a "$log"
  cp "$log" "$OUT/"
}

case $phase in
  start) setup; train_until; evaluate_and_pack ;;
  probe) setup; probe ;;
  more) train_until; evaluate_and_pack ;;
  *) echo "usage: $0 start|probe|more BUDGET_SECONDS" >&2; exit 2 ;;
esac
