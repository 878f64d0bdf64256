#!/usr/bin/env bash
# GPU run of the Franka tests and benchmark on a bare machine with torch (the `device`
# tool's second call: warp unpacked to /tmp/site from .devwarp, wheels from .whl, entry
# points from the carried l2o_mpc.egg-info). Writes logs and JSON under $OUT.
set -uo pipefail
export PYTHONUNBUFFERED=1
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site2 .whl/*.whl || exit 1
export PYTHONPATH=/tmp/site:/tmp/site2:$PWD
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv | tee $OUT/gpu.txt
python3 -c "import torch, warp, tensordict, torchrl; print('torch', torch.__version__, 'warp', warp.config.version, 'tensordict', tensordict.__version__, 'torchrl', torchrl.__version__)" 2>&1 | tail -2 | tee -a $OUT/gpu.txt
python3 -m pytest -q -p no:cacheprovider -m gpu tests/test_franka_rollout.py -rs 2>&1 | tail -8 | tee $OUT/gpu_tests.txt
for mode in rollout kernel controller; do
  python3 -m l2o.bench.franka --device cuda --mode $mode --reps ${REPS:-100} --peer-max 1000000 \
    --out $OUT/bench_gpu_$mode.json 2>&1 | grep -v "^Module\|^Warp\|Kernel cache\|/root/.cache\|CUDA Toolkit\|Devices:\|\"cpu\"\|\"cuda:0\"" \
    | tee $OUT/bench_gpu_$mode.txt
done
