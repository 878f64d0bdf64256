task: cartpole
task_version: cartpole-v1
split: validation
seed: 2000
episodes: 30
command: l2o tune cartpole --no-progress
machine: vm (x86_64, 2 cores, torch 2.13.0+cpu, Linux)
date: 2026-12-13 01:14 UTC
grid:
  update.temperature:
  - 0.01
  - 0.03
  - 0.1
  update.step_size:
  - 0.2
  - 0.5
  - 1.0
  controller.noise_std:
  - 3.0
  - 5.0
  sampler.num_knots:
  - 5
  - 6
samples:
  8:
    config:
      controller:
        noise_std: 5.0
      sampler:
        num_knots: 5
      update:
        step_size: 1.0
        temperature: 0.1
    success_rate: 0.8666666746139526
    mean_cost: 1171.7562255859375
    grid_results:
    - params: &id001
        controller.noise_std: 3.0
        sampler.num_knots: 5
        update.step_size: 0.2
        update.temperature: 0.01
      success_rate: 0.03333333507180214
      mean_cost: 134731.515625
    - params: &id002
        controller.noise_std: 3.0
        sampler.num_knots: 5
        update.step_size: 0.2
        update.temperature: 0.03
      success_rate: 0.0
      mean_cost: 124702.671875
    - params: &id003
        controller.noise_std: 3.0
        sampler.num_knots: 5
        update.step_size: 0.2
        update.temperature: 0.1
      success_rate: 0.0
      mean_cost: 113249.703125
    - params: &id004
        controller.noise_std: 3.0
        sampler.num_knots: 5
        update.step_size: 0.5
        update.temperature: 0.01
      success_rate: 0.0
      mean_cost: 1970.8128662109375
    - params: &id005
        controller.noise_std: 3.0
        sampler.num_knots: 5
        update.step_size: 0.5
        update.temperature: 0.03
      success_rate: 0.10000000149011612
      mean_cost: 7444.3193359375
    - params: &id006
        controller.noise_std: 3.0
        sampler.num_knots: 5
        update.step_size: 0.5
        update.temperature: 0.1
      success_rate: 0.0
      mean_cost: 47465.16796875
    - params: &id007
        controller.noise_std: 3.0
        sampler.num_knots: 5
        update.step_size: 1.0
        update.temperature: 0.01
      success_rate: 0.0
      mean_cost: 2334.092529296875
    - params: &id008
        controller.noise_std: 3.0
        sampler.num_knots: 5
        update.step_size: 1.0
        update.temperature: 0.03
      success_rate: 0.0
      mean_cost: 2401.0927734375
    - params: &id009
        controller.noise_std: 3.0
        sampler.num_knots: 5
        update.step_size: 1.0
        update.temperature: 0.1
      success_rate: 0.0
      mean_cost: 2482.5703125
    - params: &id010
        controller.noise_std: 3.0
        sampler.num_knots: 6
        update.step_size: 0.2
        update.temperature: 0.01
      success_rate: 0.4000000059604645
      mean_cost: 16054.1728515625
    - params: &id011
        controller.noise_std: 3.0
        sampler.num_knots: 6
        update.step_size: 0.2
        update.temperature: 0.03
      success_rate: 0.5
      mean_cost: 5250.86669921875
    - params: &id012
        controller.noise_std: 3.0
        sampler.num_knots: 6
        update.step_size: 0.2
        update.temperature: 0.1
      success_rate: 0.0
      mean_cost: 3379.00927734375
    - params: &id013
        controller.noise_std: 3.0
        sampler.num_knots: 6
        update.step_size: 0.5
        update.temperature: 0.01
      success_rate: 0.4000000059604645
      mean_cost: 4621.72412109375
    - params: &id014
        controller.noise_std: 3.0
        sampler.num_knots: 6
        update.step_size: 0.5
        update.temperature: 0.03
      success_rate: 0.03333333507180214
      mean_cost: 3414.84130859375
    - params: &id015
        controller.noise_std: 3.0
        sampler.num_knots: 6
        update.step_size: 0.5
        update.temperature: 0.1
      success_rate: 0.0
      mean_cost: 2829.88671875
    - params: &id016
        controller.noise_std: 3.0
        sampler.num_knots: 6
        update.step_size: 1.0
        update.temperature: 0.01
      success_rate: 0.5666666626930237
      mean_cost: 1362.33154296875
    - params: &id017
        controller.noise_std: 3.0
        sampler.num_knots: 6
        update.step_size: 1.0
        update.temperature: 0.03
      success_rate: 0.0
      mean_cost: 3086.684326171875
    - params: &id018
        controller.noise_std: 3.0
        sampler.num_knots: 6
        update.step_size: 1.0
        update.temperature: 0.1
      success_rate: 0.0
      mean_cost: 3269.052001953125
    - params: &id019
        controller.noise_std: 5.0
        sampler.num_knots: 5
        update.step_size: 0.2
        update.temperature: 0.01
      success_rate: 0.5
      mean_cost: 1523.0328369140625
    - params: &id020
        controller.noise_std: 5.0
        sampler.num_knots: 5
        update.step_size: 0.2
        update.temperature: 0.03
      success_rate: 0.0
      mean_cost: 30176.634765625
    - params: &id021
        controller.noise_std: 5.0
        sampler.num_knots: 5
        update.step_size: 0.2
        update.temperature: 0.1
      success_rate: 0.0
      mean_cost: 86709.875
    - params: &id022
        controller.noise_std: 5.0
        sampler.num_knots: 5
        update.step_size: 0.5
        update.temperature: 0.01
      success_rate: 0.03333333507180214
      mean_cost: 1777.81298828125
    - params: &id023
        controller.noise_std: 5.0
        sampler.num_knots: 5
        update.step_size: 0.5
        update.temperature: 0.03
      success_rate: 0.03333333507180214
      mean_cost: 1913.4395751953125
    - params: &id024
        controller.noise_std: 5.0
        sampler.num_knots: 5
        update.step_size: 0.5
        update.temperature: 0.1
      success_rate: 0.13333334028720856
      mean_cost: 2149.636962890625
    - params: &id025
        controller.noise_std: 5.0
        sampler.num_knots: 5
        update.step_size: 1.0
        update.temperature: 0.01
      success_rate: 0.0
      mean_cost: 1961.7371826171875
    - params: &id026
        controller.noise_std: 5.0
        sampler.num_knots: 5
        update.step_size: 1.0
        update.temperature: 0.03
      success_rate: 0.0
      mean_cost: 1921.859619140625
    - params: &id027
        controller.noise_std: 5.0
        sampler.num_knots: 5
        update.step_size: 1.0
        update.temperature: 0.1
      success_rate: 0.8666666746139526
      mean_cost: 1171.7562255859375
    - params: &id028
        controller.noise_std: 5.0
        sampler.num_knots: 6
        update.step_size: 0.2
        update.temperature: 0.01
      success_rate: 0.6666666865348816
      mean_cost: 1332.447509765625
    - params: &id029
        controller.noise_std: 5.0
        sampler.num_knots: 6
        update.step_size: 0.2
        update.temperature: 0.03
      success_rate: 0.3333333432674408
      mean_cost: 1796.2662353515625
    - params: &id030
        controller.noise_std: 5.0
        sampler.num_knots: 6
        update.step_size: 0.2
        update.temperature: 0.1
      success_rate: 0.0
      mean_cost: 2595.7451171875
    - params: &id031
        controller.noise_std: 5.0
        sampler.num_knots: 6
        update.step_size: 0.5
        update.temperature: 0.01
      success_rate: 0.5
      mean_cost: 1432.315185546875
    - params: &id032
        controller.noise_std: 5.0
        sampler.num_knots: 6
        update.step_size: 0.5
        update.temperature: 0.03
      success_rate: 0.06666667014360428
      mean_cost: 1976.6263427734375
    - params: &id033
        controller.noise_std: 5.0
        sampler.num_knots: 6
        update.step_size: 0.5
        update.temperature: 0.1
      success_rate: 0.03333333507180214
      mean_cost: 2650.0
    - params: &id034
        controller.noise_std: 5.0
        sampler.num_knots: 6
        update.step_size: 1.0
        update.temperature: 0.01
      success_rate: 0.36666667461395264
      mean_cost: 1575.86962890625
    - params: &id035
        controller.noise_std: 5.0
        sampler.num_knots: 6
        update.step_size: 1.0
        update.temperature: 0.03
      success_rate: 0.0
      mean_cost: 2313.950439453125
    - params: &id036
        controller.noise_std: 5.0
        sampler.num_knots: 6
        update.step_size: 1.0
        update.temperature: 0.1
      success_rate: 0.0
      mean_cost: 3283.9833984375
  4:
    config:
      controller:
        noise_std: 5.0
      sampler:
        num_knots: 6
      update:
        step_size: 0.2
        temperature: 0.01
    success_rate: 0.7333333492279053
    mean_cost: 1525.1307373046875
    grid_results:
    - params: *id001
      success_rate: 0.10000000149011612
      mean_cost: 13291.720703125
    - params: *id002
      success_rate: 0.13333334028720856
      mean_cost: 10020.10546875
    - params: *id003
      success_rate: 0.0
      mean_cost: 10565.216796875
    - params: *id004
      success_rate: 0.03333333507180214
      mean_cost: 23413.375
    - params: *id005
      success_rate: 0.0
      mean_cost: 21984.029296875
    - params: *id006
      success_rate: 0.0
      mean_cost: 25143.830078125
    - params: *id007
      success_rate: 0.0
      mean_cost: 28691.478515625
    - params: *id008
      success_rate: 0.0
      mean_cost: 18637.736328125
    - params: *id009
      success_rate: 0.0
      mean_cost: 42794.10546875
    - params: *id010
      success_rate: 0.4000000059604645
      mean_cost: 8115.37255859375
    - params: *id011
      success_rate: 0.46666666865348816
      mean_cost: 3722.757568359375
    - params: *id012
      success_rate: 0.0
      mean_cost: 5230.384765625
    - params: *id013
      success_rate: 0.23333333432674408
      mean_cost: 6808.78857421875
    - params: *id014
      success_rate: 0.03333333507180214
      mean_cost: 4655.10986328125
    - params: *id015
      success_rate: 0.0
      mean_cost: 7938.4775390625
    - params: *id016
      success_rate: 0.06666667014360428
      mean_cost: 15527.193359375
    - params: *id017
      success_rate: 0.0
      mean_cost: 13075.224609375
    - params: *id018
      success_rate: 0.0
      mean_cost: 17748.619140625
    - params: *id019
      success_rate: 0.03333333507180214
      mean_cost: 17068.880859375
    - params: *id020
      success_rate: 0.06666667014360428
      mean_cost: 8277.900390625
    - params: *id021
      success_rate: 0.0
      mean_cost: 5816.45068359375
    - params: *id022
      success_rate: 0.06666667014360428
      mean_cost: 17161.591796875
    - params: *id023
      success_rate: 0.10000000149011612
      mean_cost: 13281.80859375
    - params: *id024
      success_rate: 0.0
      mean_cost: 6092.65380859375
    - params: *id025
      success_rate: 0.0
      mean_cost: 21165.4609375
    - params: *id026
      success_rate: 0.0
      mean_cost: 12358.16015625
    - params: *id027
      success_rate: 0.0
      mean_cost: 5376.76904296875
    - params: *id028
      success_rate: 0.7333333492279053
      mean_cost: 1525.1307373046875
    - params: *id029
      success_rate: 0.2666666805744171
      mean_cost: 1677.778076171875
    - params: *id030
      success_rate: 0.0
      mean_cost: 2550.05712890625
    - params: *id031
      success_rate: 0.6666666865348816
      mean_cost: 1760.51123046875
    - params: *id032
      success_rate: 0.03333333507180214
      mean_cost: 2773.99267578125
    - params: *id033
      success_rate: 0.0
      mean_cost: 2997.72314453125
    - params: *id034
      success_rate: 0.20000000298023224
      mean_cost: 9723.978515625
    - params: *id035
      success_rate: 0.0
      mean_cost: 3415.5146484375
    - params: *id036
      success_rate: 0.0
      mean_cost: 12622.29296875
  2:
    config:
      controller:
        noise_std: 5.0
      sampler:
        num_knots: 6
      update:
        step_size: 0.2
        temperature: 0.03
    success_rate: 0.0
    mean_cost: 12692.48046875
    grid_results:
    - params: *id001
      success_rate: 0.0
      mean_cost: 20569.087890625
    - params: *id002
      success_rate: 0.0
      mean_cost: 20293.380859375
    - params: *id003
      success_rate: 0.0
      mean_cost: 20926.6640625
    - params: *id004
      success_rate: 0.0
      mean_cost: 26873.0546875
    - params: *id005
      success_rate: 0.0
      mean_cost: 25666.77734375
    - params: *id006
      success_rate: 0.0
      mean_cost: 27054.498046875
    - params: *id007
      success_rate: 0.0
      mean_cost: 30809.455078125
    - params: *id008
      success_rate: 0.0
      mean_cost: 30908.583984375
    - params: *id009
      success_rate: 0.0
      mean_cost: 32560.90234375
    - params: *id010
      success_rate: 0.0
      mean_cost: 20482.443359375
    - params: *id011
      success_rate: 0.0
      mean_cost: 20644.287109375
    - params: *id012
      success_rate: 0.0
      mean_cost: 21264.84375
    - params: *id013
      success_rate: 0.0
      mean_cost: 23807.125
    - params: *id014
      success_rate: 0.0
      mean_cost: 22762.05859375
    - params: *id015
      success_rate: 0.0
      mean_cost: 23574.16796875
    - params: *id016
      success_rate: 0.0
      mean_cost: 28121.455078125
    - params: *id017
      success_rate: 0.0
      mean_cost: 28593.76953125
    - params: *id018
      success_rate: 0.0
      mean_cost: 29254.537109375
    - params: *id019
      success_rate: 0.0
      mean_cost: 19157.486328125
    - params: *id020
      success_rate: 0.0
      mean_cost: 19076.06640625
    - params: *id021
      success_rate: 0.0
      mean_cost: 20418.8359375
    - params: *id022
      success_rate: 0.0
      mean_cost: 23801.857421875
    - params: *id023
      success_rate: 0.0
      mean_cost: 22239.595703125
    - params: *id024
      success_rate: 0.0
      mean_cost: 24782.93359375
    - params: *id025
      success_rate: 0.0
      mean_cost: 25574.982421875
    - params: *id026
      success_rate: 0.0
      mean_cost: 25119.541015625
    - params: *id027
      success_rate: 0.0
      mean_cost: 29215.93359375
    - params: *id028
      success_rate: 0.0
      mean_cost: 13153.3154296875
    - params: *id029
      success_rate: 0.0
      mean_cost: 12692.48046875
    - params: *id030
      success_rate: 0.0
      mean_cost: 13741.2685546875
    - params: *id031
      success_rate: 0.0
      mean_cost: 20720.7109375
    - params: *id032
      success_rate: 0.0
      mean_cost: 19651.912109375
    - params: *id033
      success_rate: 0.0
      mean_cost: 19671.70703125
    - params: *id034
      success_rate: 0.0
      mean_cost: 24081.076171875
    - params: *id035
      success_rate: 0.0
      mean_cost: 22514.509765625
    - params: *id036
      success_rate: 0.0
      mean_cost: 27474.705078125
wall_s: 163.5
