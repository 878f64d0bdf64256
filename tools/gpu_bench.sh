#!/usr/bin/env bash
# Every GPU figure of docs/benchmarks.md in one run (< 8 minutes on one H100), on a bare
# machine with torch: warp unpacked to /tmp/site (../shared/device/carry-warp.sh, as for
# tools/gpu_franka.sh), the wheels in .whl/ (tensordict, torchrl and pytorch-mppi for the
# Python there; pytorch-mppi's is pure Python) and, for the Franka Obstacles task, .whlmj/
# (mujoco), entry points from l2o_mpc.egg-info.
# Writes $OUT/gpu_bench_log.txt and one JSON per benchmark under $OUT.
#
# What it runs, in order (each step has its own time limit, and every step's limit is cut
# to what the whole run's BUDGET leaves, keeping TEST_S seconds for the tests at the end):
#   1. l2o bench franka --mode graph at B = 1, N in 16..1024, with the serial rollout
#      kernel and the horizon-parallel one (dynamics rollout: serial | horizon);
#   2. --mode learned: the Franka Obstacles step (collision cost) with the learned_residual
#      rule of the preset's shape at N = 16, p50 and p99, eager and as one CUDA graph, both
#      rollouts; untrained (random initial weights) unless L2O_LEARNED_CHECKPOINT names a
#      checkpoint;
#   3. --mode graph at N = 512, B in {128, 1024, 2048}: batched state-steps/s, both rollouts;
#   4. --mode split: the rollout + cost kernels alone (a Warp graph of 10 launches
#      replayed), serial against horizon-parallel at 1..30 steps per thread, N in
#      {16, 512}, B in {1, 128, 1024} (calibrates franka_warp_hpar.steps_per_thread);
#   5. --mode rollout (the fused rollout + cost with its copies), both rollouts, B in {1, 128};
#   6. --profile on cuda: the eager step by stage;
#   7. --mode controller: Warp against the torch reference (pytorch-kinematics, when
#      installed there) on the GPU;
#   8. l2o bench cartpole --device cuda: l2o against pytorch_mppi's MPPI_Batched (eager);
#   9. pytest -m gpu over the test files that hold CUDA tests.
# Env: REPS (default 50), SAMPLES (16,32,64,128,256,512,1024), BUDGET (450 s), TEST_S (60 s),
# L2O_LEARNED_CHECKPOINT (a learned_residual checkpoint for step 2), DEVICE (cuda).
# DEVICE=cpu is a dry run of every step on this machine's CPU at small sizes (graph mode
# needs CUDA: there the eager controller step stands in for it, and the learned step is
# eager only), e.g. DEVICE=cpu REPS=2 SAMPLES=16 bash tools/gpu_bench.sh.
set -uo pipefail
export PYTHONUNBUFFERED=1 MUJOCO_GL=${MUJOCO_GL:-disable}
OUT=${OUT:-runs/gpu}
DEVICE=${DEVICE:-cuda}
mkdir -p "$OUT"
log=$OUT/gpu_bench_log.txt
begin=$(date +%s)
budget=${BUDGET:-450}
test_s=${TEST_S:-60}
if [ "$DEVICE" = cuda ]; then
  wheels=$(ls .whl/*.whl .whlmj/*.whl 2>/dev/null)
  if [ -n "$wheels" ]; then
    # shellcheck disable=SC2086
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
      --target /tmp/site2 $wheels || exit 1
  fi
  export PYTHONPATH=/tmp/site:/tmp/site2:$PWD
  sizes_b=128,1024,2048 sizes_n=512 rollout_b=1,128 rollout_n=16,512 split_b=1,128,1024
  graph=graph
  cart=(--samples 8,64,512,1024 --batch 1,30,128)
  eager_reps=20
else
  export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}
  sizes_b=2 sizes_n=16 rollout_b=1,2 rollout_n=16 split_b=1,2 graph=controller
  cart=(--samples 8 --batch 1)
  eager_reps=${REPS:-20}
fi
reps=${REPS:-50}
samples=${SAMPLES:-16,32,64,128,256,512,1024}
learned_reps=$((reps * 20))
filter='^Module\|^Warp\|Kernel cache\|/root/.cache\|CUDA Toolkit\|Devices:\|"cpu"\|"cuda:0"\|USDT'
{
  date -u +"%Y-%m-%d %H:%M:%S UTC"
  if command -v nvidia-smi >/dev/null; then
    nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv
  else
    cpus=$(getconf _NPROCESSORS_ONLN)
    echo "no nvidia-smi: $DEVICE, $cpus CPUs, load $(cut -d' ' -f1-3 /proc/loadavg)"
  fi
  python3 -c "
import importlib
names = 'torch warp tensordict torchrl pytorch_mppi pytorch_kinematics mujoco'.split()
for name in names:
    try:
        m = importlib.import_module(name)
    except ImportError as exc:
        print(name, 'missing:', exc)
        continue
    print(name, getattr(getattr(m, 'config', None), 'version', None) or getattr(m, '__version__', 'present'))
" 2>&1 | grep -v "$filter"
} 2>&1 | tee "$log"
step() {  # step NAME SECONDS COMMAND...  (the limit is cut to what the budget leaves)
  local name=$1 limit=$2
  shift 2
  local left=$((budget - test_s - ($(date +%s) - begin)))
  [ "$limit" -le "$left" ] || limit=$left
  if [ "$limit" -lt 10 ]; then
    echo "== $name: skipped, ${left}s of the budget left" | tee -a "$log"
    return
  fi
  echo "== $name ($(date -u +%H:%M:%S) UTC, limit ${limit}s)" | tee -a "$log"
  timeout "$limit" "$@" 2>&1 | grep -v "$filter" | tee -a "$log"
  local rc=${PIPESTATUS[0]}
  [ "$rc" = 0 ] || echo "   ($name: exit status $rc)" | tee -a "$log"
}
# one process for both rollout kernels (imports and kernel builds once): "${both[@]}" ARGS...
# JSON; ROLLOUT in the JSON path is replaced by the kernel's name
both=(python3 -c '
import sys
from l2o.bench.franka import main
*args, out = sys.argv[1:]
runs = [("--rollout", r, "--out", out.replace("ROLLOUT", r)) for r in ("serial", "horizon")]
sys.exit(max([main([*args, *run]) for run in runs]))')
# the torch reference needs pytorch-kinematics: without it, time the Warp side alone
peer=""
grep -q '^pytorch_kinematics missing' "$log" && peer="--no-peer"
dev=(--device "$DEVICE")
ckpt=()
[ -n "${L2O_LEARNED_CHECKPOINT:-}" ] && ckpt=(--checkpoint "$L2O_LEARNED_CHECKPOINT")
step "franka $graph, B=1, serial and horizon rollouts" 120 "${both[@]}" "${dev[@]}" \
  --mode "$graph" --samples "$samples" --batch 1 --reps "$reps" --no-peer \
  "$OUT/bench_gpu_graph_ROLLOUT.json"
step "franka obstacles learned step, N=16, serial and horizon rollouts" 75 "${both[@]}" \
  "${dev[@]}" --mode learned --samples 16 --batch 1 --reps "$learned_reps" "${ckpt[@]}" \
  "$OUT/bench_gpu_learned_ROLLOUT.json"
step "franka $graph throughput, N=$sizes_n, B=$sizes_b, both rollouts" 100 "${both[@]}" \
  "${dev[@]}" --mode "$graph" --samples "$sizes_n" --batch "$sizes_b" --reps "$reps" \
  --no-peer "$OUT/bench_gpu_throughput_ROLLOUT.json"
step "franka kernels split over the horizon" 45 python3 -m l2o.bench.franka "${dev[@]}" \
  --mode split --samples "$rollout_n" --batch "$split_b" --reps "$reps" \
  --out "$OUT/bench_gpu_split.json"
step "franka rollout, serial and horizon" 50 "${both[@]}" "${dev[@]}" --mode rollout \
  --samples "$rollout_n" --batch "$rollout_b" --reps "$reps" --no-peer \
  "$OUT/bench_gpu_rollout_ROLLOUT.json"
step "franka profile" 40 python3 -m l2o.bench.franka "${dev[@]}" --profile \
  --samples "$rollout_n" --batch "$rollout_b" --reps "$reps" --out "$OUT/bench_gpu_profile.json"
step "franka controller" 60 python3 -m l2o.bench.franka "${dev[@]}" --mode controller \
  --samples "$rollout_n" --batch "$rollout_b" --reps "$eager_reps" --peer-max 70000 $peer \
  --out "$OUT/bench_gpu_controller.json"
step "cartpole" 60 python3 -m l2o bench cartpole --device "$DEVICE" "${cart[@]}" \
  --reps "$eager_reps" --warmup 3 --out "$OUT/bench_gpu_cartpole.json"
test_s=0
# only the files that hold CUDA tests: collecting the whole suite takes longer than they run
mapfile -t gpu_tests < <(grep -l 'mark.gpu' tests/test_*.py)
step "pytest -m gpu tests/" 60 python3 -m pytest -q -p no:cacheprovider -m gpu "${gpu_tests[@]}" \
  --continue-on-collection-errors -rs -W ignore::DeprecationWarning
date -u +"done %H:%M:%S UTC ($(($(date +%s) - begin)) s)" | tee -a "$log"
