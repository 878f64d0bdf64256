#!/usr/bin/env bash
# Franka Obstacles tune / eval on the device machine (16 CPU cores + one GPU): one process
# per sample count, side by side, controller and model on CUDA, plant (MuJoCo) and judge
# (FCL) on the CPU. Call 1 (`setup1`) parks warp's first half and installs python-fcl and
# mujoco; call 2 (`setup2 tune`) unpacks warp, installs the rest and tunes; call 3 (`eval`).
set -uo pipefail
export PYTHONUNBUFFERED=1
stage=$1; shift
if [ "$stage" = setup1 ]; then
  mkdir -p /tmp/w /tmp/site && cp .devwarp/p1/warp.tar.xz.aa /tmp/w/ &&
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .whl_obst1/*.whl
  ls /tmp/site; exit $?
fi
if [ ! -d /tmp/site/warp ]; then
  cat /tmp/w/warp.tar.xz.aa .devwarp/p2/warp.tar.xz.ab | tar xJ -C /tmp/site || exit 1
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site2 .whl_obst2/*.whl || exit 1
fi
export PYTHONPATH=/tmp/site:/tmp/site2:$PWD
L2O="python3 -m l2o --threads 1"
samples="${SAMPLES:-512 256 128 64 32 16}"
mkdir -p /tmp/logs
if [ -n "${PROBE:-}" ]; then
  for n in $PROBE; do python3 runs/obst/timing.py $n 30 cuda 2>&1 | tail -n 2; done
fi
if [ "$stage" = tune ]; then
  for n in $samples; do
    $L2O tune franka_obstacles device=cuda --samples $n --no-progress --out runs/tune_obst/$n.yaml > /tmp/logs/tune_$n.log 2>&1 &
  done
  wait
  python3 tools/merge_obstacles.py tune runs/tune_obst $OUT/franka_obstacles_tuned.yaml $samples
  tail -n 3 /tmp/logs/tune_*.log; tail -n 60 /tmp/logs/tune_*.log > $OUT/tune_logs.txt
fi
if [ "$stage" = eval ]; then
  split=${SPLIT:-test}
  if [ -n "${FEAS:-}" ]; then
    for sp in $FEAS; do
      timeout ${FEAS_S:-400} python3 tools/obstacles_feasibility.py $sp $OUT/feasibility_$sp.json > /tmp/logs/feas_$sp.log 2>&1 &
    done
  fi
  for n in $samples; do
    $L2O eval franka_obstacles device=cuda eval.split=$split eval.tuned=$PWD/l2o/configs/tuned/franka_obstacles.yaml --samples $n --no-progress --out runs/eval_obst_${split}_$n > /tmp/logs/eval_${split}_$n.log 2>&1 &
  done
  wait
  python3 tools/merge_obstacles.py eval runs/eval_obst_${split} $OUT/eval_${split}.json $samples
  tail -n 3 /tmp/logs/eval_*.log; tail -n 30 /tmp/logs/* > $OUT/eval_logs.txt
fi
if [ "$stage" = full ]; then
  # tune the large N here, then evaluate them on the test split, and them plus $GEN on
  # the generalisation split (the small N's tuned values from runs/tune_obst/partial.yaml),
  # with the feasibility bounds of both splits alongside; every job under a time limit
  for sp in test generalization; do
    timeout ${FEAS_S:-500} python3 tools/obstacles_feasibility.py $sp $OUT/feasibility_$sp.json > /tmp/logs/feas_$sp.log 2>&1 &
  done
  pids=""
  for n in $samples; do
    timeout ${TUNE_S:-300} $L2O tune franka_obstacles device=cuda --samples $n --no-progress --out runs/tune_obst/$n.yaml > /tmp/logs/tune_$n.log 2>&1 &
    pids="$pids $!"
  done
  wait $pids
  python3 tools/merge_obstacles.py tune runs/tune_obst runs/tune_obst/device.yaml $samples && cp runs/tune_obst/device.yaml $OUT/device_tuned.yaml
  python3 - <<'PY'
import yaml
a = yaml.safe_load(open("runs/tune_obst/device.yaml")); b = yaml.safe_load(open("runs/tune_obst/partial.yaml"))
b["samples"].update(a["samples"]); open("runs/tune_obst/all.yaml", "w").write(yaml.safe_dump(b))
PY
  pids=""
  for n in $samples; do
    timeout ${EVAL_S:-200} $L2O eval franka_obstacles device=cuda eval.tuned=$PWD/runs/tune_obst/all.yaml --samples $n --no-progress --out runs/eval_obst_test_$n > /tmp/logs/eval_test_$n.log 2>&1 &
    pids="$pids $!"
  done
  for n in $samples $GEN; do
    timeout ${EVAL_S:-200} $L2O eval franka_obstacles device=cuda eval.split=generalization eval.tuned=$PWD/runs/tune_obst/all.yaml --samples $n --no-progress --out runs/eval_obst_generalization_$n > /tmp/logs/eval_gen_$n.log 2>&1 &
    pids="$pids $!"
  done
  wait $pids
  python3 tools/merge_obstacles.py eval runs/eval_obst_test $OUT/eval_test.json $samples
  python3 tools/merge_obstacles.py eval runs/eval_obst_generalization $OUT/eval_generalization.json $samples $GEN
  wait
  tail -n 25 /tmp/logs/* > $OUT/logs.txt
fi
