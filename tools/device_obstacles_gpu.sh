#!/usr/bin/env bash
# Train and evaluate the Franka Obstacles learner (franka_obstacles_l2o_gpu.yaml) on the
# `device` tool's GPU machine, over three back-to-back calls (the machine stays warm ~30 s
# between calls; /tmp and the ignored runs/ folder survive while it does):
#   1) carry [".devwarp/p1"]:  mkdir -p /tmp/w && cp .devwarp/p1/* /tmp/w/
#   2) carry [".devwarp/p2", ".whl", ".whlmj", "l2o_mpc.egg-info"]:
#        bash tools/device_obstacles_gpu.sh start 560
#      unpacks warp (../shared/device/carry-warp.sh's parts, re-split at 60 MB so that
#      call 2 also carries the mujoco wheels in .whlmj), installs the wheels, runs the CUDA
#      DAgger test, then trains until 560 s after the call began.
#   3) carry ["l2o_mpc.egg-info"]:  bash tools/device_obstacles_gpu.sh finish 570
#      resumes training, closes the run at the last finished iteration if time runs short
#      (train.iterations=K, a no-op resume that writes final.pt), evaluates the learner and
#      MPPI at 16 samples on the test and generalisation episodes, plots Figure 3, and packs
#      what comes back under $OUT: results.tar.gz (logs, eval tables, history, plots) and
#      the learner's weights in float16 (final_fp16.pt.part-*; `cat` them together).
set -uo pipefail
export PYTHONUNBUFFERED=1 MUJOCO_GL=egl
OUT=${OUT:-runs/device}
phase=$1
budget=${2:-560}
begin=$(date +%s)
left() { echo $((budget - ($(date +%s) - begin))); }
run=runs/train_franka_obstacles_l2o_gpu
log=runs/device_obstacles_log.txt
mkdir -p runs "$OUT"
export PYTHONPATH=/tmp/site:/tmp/site2:$PWD
l2o() { python3 -m l2o --threads 8 "$@"; }
filter='^Module\|^Warp\|Kernel cache\|/root/.cache\|CUDA Toolkit\|Devices:\|"cpu"\|"cuda:0"'

if [ "$phase" = start ]; then
  cp .devwarp/p2/* /tmp/w/ && mkdir -p /tmp/site && cat /tmp/w/warp.tar.xz.* | xz -d | tar xf - -C /tmp/site || exit 1
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site2 .whl/*.whl .whlmj/*.whl || exit 1
  {
    date -u +"start %Y-%m-%d %H:%M:%S UTC"
    nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv
    nproc
    python3 -c "import torch, warp, tensordict, torchrl, mujoco, fcl; print('torch', torch.__version__, 'warp', warp.config.version, 'tensordict', tensordict.__version__, 'torchrl', torchrl.__version__, 'mujoco', mujoco.__version__)" 2>&1 | tail -1
  } 2>&1 | tee "$log"
  timeout 120 python3 -m pytest -q -p no:cacheprovider -m gpu tests/test_dagger.py -x -W ignore::DeprecationWarning 2>&1 \
    | grep -v "$filter" | tail -15 | tee -a "$log"
  [ "${PIPESTATUS[0]}" = 0 ] || { echo "CUDA DAgger test failed: not training" | tee -a "$log"; cp "$log" "$OUT/"; exit 1; }
  echo "== train ($(date -u +%H:%M:%S) UTC, $(left) s left)" | tee -a "$log"
  timeout -s INT "$(left)" python3 -m l2o --threads 8 train franka_obstacles_l2o_gpu 2>&1 | grep -v "$filter" | tee -a "$log"
  cp "$log" "$OUT/"
  exit 0
fi

# finish
echo "== resume ($(date -u +%H:%M:%S) UTC)" | tee -a "$log"
[ -f "$run/M16/final.pt" ] || timeout -s INT $(($(left) - 170)) python3 -m l2o --threads 8 train franka_obstacles_l2o_gpu --resume 2>&1 | grep -v "$filter" | tee -a "$log"
if [ ! -f "$run/M16/final.pt" ]; then
  k=$(python3 -c "import torch; print(torch.load('$run/M16/checkpoint.pt', weights_only=False, map_location='cpu')['iteration'])")
  echo "== closing the run after iteration $k" | tee -a "$log"
  python3 -m l2o --threads 8 train franka_obstacles_l2o_gpu --resume "train.iterations=$k" 2>&1 | grep -v "$filter" | tee -a "$log"
fi
echo "== eval ($(date -u +%H:%M:%S) UTC, $(left) s left)" | tee -a "$log"
for split in test generalization; do
  timeout 100 python3 -m l2o --threads 8 eval franka_obstacles_l2o_gpu --methods mppi,l2o "eval.split=$split" \
    --out "runs/eval_obst_gpu_$split" 2>&1 | grep -v "$filter" | grep -v "^eval" | tail -12 | tee -a "$log"
done
echo "== paths ($(date -u +%H:%M:%S) UTC, $(left) s left)" | tee -a "$log"
timeout 60 python3 -m l2o --threads 8 plot paths franka_obstacles_l2o_gpu --methods mppi@512,mppi@16,l2o@16 \
  --episodes 0,1,2 --out runs/paths_obst_gpu.png 2>&1 | grep -v "$filter" | tail -3 | tee -a "$log"
timeout 40 python3 -m l2o --threads 8 plot paths franka_obstacles_l2o_gpu --methods mppi@512,mppi@16,l2o@16 \
  --episodes 0 --split generalization --out runs/paths_obst_gpu_3obst.png 2>&1 | grep -v "$filter" | tail -3 | tee -a "$log"
date -u +"done %H:%M:%S UTC" | tee -a "$log"
tar czf "$OUT/results.tar.gz" "$log" runs/eval_obst_gpu_* runs/paths_obst_gpu*.png "$run/learned.yaml" \
  "$run/M16/history.json" "$run/M16/loss_curve.png" "$run/bootstrap/state.pt" 2>/dev/null
python3 -c "
import torch
d = torch.load('$run/M16/final.pt', weights_only=False, map_location='cpu')
d['model'] = {k: v.half() if v.is_floating_point() else v for k, v in d['model'].items()}
torch.save(d, '/tmp/final_fp16.pt')" && split -b 15M /tmp/final_fp16.pt "$OUT/final_fp16.pt.part-"
ls -la "$OUT"
