task: franka_obstacles
task_version: franka_obstacles-v1
split: validation
seed: 2200
episodes: 30
command: l2o --threads 1 tune franka_obstacles --samples 32,16 --no-progress --out
  runs/tune_obst/cpu_32_16.yaml; l2o --threads 1 tune runs/tune_obst/grid4.yaml --samples
  64,128 --no-progress --out runs/tune_obst/cpu_64_128.yaml
machine: vm (x86_64, 2 cores, torch 2.13.0+cpu, Linux)
date: 2026-12-13 03:53 UTC (N=32,16); 2026-12-13 04:07 UTC (N=64,128)
grid:
  N=64,128 (runs/tune_obst/grid4.yaml):
    controller.noise_std:
    - 0.02
    - 0.03
    update.temperature:
    - 0.01
    - 0.03
  N=32,16:
    controller.noise_std:
    - 0.02
    - 0.03
    - 0.05
    update.temperature:
    - 0.01
    - 0.03
samples:
  512:
    config:
      controller:
        noise_std: 0.03
      update:
        temperature: 0.01
    note: 'not tuned separately (CPU time): N=128''s values'
    success_rate: null
    mean_cost: null
    grid_results: []
  256:
    config:
      controller:
        noise_std: 0.03
      update:
        temperature: 0.01
    note: 'not tuned separately (CPU time): N=128''s values'
    success_rate: null
    mean_cost: null
    grid_results: []
  128:
    config:
      controller:
        noise_std: 0.03
      update:
        temperature: 0.01
    success_rate: 0.6000000238418579
    mean_cost: 58.48469543457031
    grid_results:
    - params: &id001
        controller.noise_std: 0.02
        update.temperature: 0.01
      success_rate: 0.46666666865348816
      mean_cost: 62.61138153076172
    - params: &id002
        controller.noise_std: 0.02
        update.temperature: 0.03
      success_rate: 0.5
      mean_cost: 63.13084030151367
    - params: &id003
        controller.noise_std: 0.03
        update.temperature: 0.01
      success_rate: 0.6000000238418579
      mean_cost: 58.48469543457031
    - params: &id004
        controller.noise_std: 0.03
        update.temperature: 0.03
      success_rate: 0.5333333611488342
      mean_cost: 58.59375
  64:
    config:
      controller:
        noise_std: 0.02
      update:
        temperature: 0.01
    success_rate: 0.5666666626930237
    mean_cost: 66.77445983886719
    grid_results:
    - params: *id001
      success_rate: 0.5666666626930237
      mean_cost: 66.77445983886719
    - params: *id002
      success_rate: 0.4333333373069763
      mean_cost: 72.44140625
    - params: *id003
      success_rate: 0.5
      mean_cost: 68.1734390258789
    - params: *id004
      success_rate: 0.46666666865348816
      mean_cost: 71.0822525024414
  32:
    config:
      controller:
        noise_std: 0.02
      update:
        temperature: 0.03
    success_rate: 0.5
    mean_cost: 81.82347869873047
    grid_results:
    - params: &id005
        controller.noise_std: 0.02
        update.temperature: 0.01
      success_rate: 0.46666666865348816
      mean_cost: 80.93268585205078
    - params: &id006
        controller.noise_std: 0.02
        update.temperature: 0.03
      success_rate: 0.5
      mean_cost: 81.82347869873047
    - params: &id007
        controller.noise_std: 0.03
        update.temperature: 0.01
      success_rate: 0.4000000059604645
      mean_cost: 82.19324493408203
    - params: &id008
        controller.noise_std: 0.03
        update.temperature: 0.03
      success_rate: 0.4333333373069763
      mean_cost: 80.65774536132812
    - params: &id009
        controller.noise_std: 0.05
        update.temperature: 0.01
      success_rate: 0.30000001192092896
      mean_cost: 80.51335906982422
    - params: &id010
        controller.noise_std: 0.05
        update.temperature: 0.03
      success_rate: 0.36666667461395264
      mean_cost: 81.58557891845703
  16:
    config:
      controller:
        noise_std: 0.02
      update:
        temperature: 0.01
    success_rate: 0.20000000298023224
    mean_cost: 137.20452880859375
    grid_results:
    - params: *id005
      success_rate: 0.20000000298023224
      mean_cost: 137.20452880859375
    - params: *id006
      success_rate: 0.20000000298023224
      mean_cost: 137.5253143310547
    - params: *id007
      success_rate: 0.1666666716337204
      mean_cost: 148.91506958007812
    - params: *id008
      success_rate: 0.20000000298023224
      mean_cost: 149.58547973632812
    - params: *id009
      success_rate: 0.13333334028720856
      mean_cost: 154.8156280517578
    - params: *id010
      success_rate: 0.13333334028720856
      mean_cost: 152.0685272216797
wall_s: 2501.2
note: 'Two l2o tune runs merged (CPU, one after the other): N=32,16 on the config''s
  6-point grid, N=64,128 on its 4-point subset (noise_std 0.05 lost at N=32 and 16);
  N=512,256 not tuned (they would take ~12 and ~6 min per grid point on this 2-core
  VM) and use N=128''s values.'
