task: franka_reacher
task_version: franka_reacher-v2
split: validation
seed: 2100
episodes: 30
command: l2o --threads 1 tune franka_reacher --no-progress --out runs/tune_franka_s2/tuned.yaml
  'tune.grid={"controller.noise_std":[0.02,0.03,0.045],"update.temperature":[0.003,0.01,0.03,0.1,1.0]}'
  (the grid franka_reacher.yaml now ships; copied here from runs/tune_franka_s2/)
machine: vm (x86_64, 2 cores, torch 2.13.0+cpu, Linux)
date: 2026-12-13 03:32 UTC
grid:
  controller.noise_std:
  - 0.02
  - 0.03
  - 0.045
  update.temperature:
  - 0.003
  - 0.01
  - 0.03
  - 0.1
  - 1.0
samples:
  64:
    config:
      controller:
        noise_std: 0.045
      update:
        temperature: 0.01
    success_rate: 1.0
    mean_cost: 33.210105895996094
    grid_results:
    - params: &id001
        controller.noise_std: 0.02
        update.temperature: 0.003
      success_rate: 1.0
      mean_cost: 35.93919372558594
    - params: &id002
        controller.noise_std: 0.02
        update.temperature: 0.01
      success_rate: 1.0
      mean_cost: 36.072120666503906
    - params: &id003
        controller.noise_std: 0.02
        update.temperature: 0.03
      success_rate: 1.0
      mean_cost: 36.40864944458008
    - params: &id004
        controller.noise_std: 0.02
        update.temperature: 0.1
      success_rate: 1.0
      mean_cost: 37.22761154174805
    - params: &id005
        controller.noise_std: 0.02
        update.temperature: 1.0
      success_rate: 1.0
      mean_cost: 45.44537353515625
    - params: &id006
        controller.noise_std: 0.03
        update.temperature: 0.003
      success_rate: 1.0
      mean_cost: 34.11170196533203
    - params: &id007
        controller.noise_std: 0.03
        update.temperature: 0.01
      success_rate: 1.0
      mean_cost: 33.97593307495117
    - params: &id008
        controller.noise_std: 0.03
        update.temperature: 0.03
      success_rate: 1.0
      mean_cost: 34.64768981933594
    - params: &id009
        controller.noise_std: 0.03
        update.temperature: 0.1
      success_rate: 0.9666666388511658
      mean_cost: 36.19156265258789
    - params: &id010
        controller.noise_std: 0.03
        update.temperature: 1.0
      success_rate: 1.0
      mean_cost: 38.785011291503906
    - params: &id011
        controller.noise_std: 0.045
        update.temperature: 0.003
      success_rate: 1.0
      mean_cost: 33.445194244384766
    - params: &id012
        controller.noise_std: 0.045
        update.temperature: 0.01
      success_rate: 1.0
      mean_cost: 33.210105895996094
    - params: &id013
        controller.noise_std: 0.045
        update.temperature: 0.03
      success_rate: 1.0
      mean_cost: 33.34565353393555
    - params: &id014
        controller.noise_std: 0.045
        update.temperature: 0.1
      success_rate: 0.9666666388511658
      mean_cost: 34.735679626464844
    - params: &id015
        controller.noise_std: 0.045
        update.temperature: 1.0
      success_rate: 1.0
      mean_cost: 36.59041213989258
  32:
    config:
      controller:
        noise_std: 0.045
      update:
        temperature: 0.01
    success_rate: 1.0
    mean_cost: 37.49774169921875
    grid_results:
    - params: *id001
      success_rate: 0.9666666388511658
      mean_cost: 39.192893981933594
    - params: *id002
      success_rate: 1.0
      mean_cost: 39.20427703857422
    - params: *id003
      success_rate: 0.9666666388511658
      mean_cost: 39.84934997558594
    - params: *id004
      success_rate: 0.9666666388511658
      mean_cost: 40.13327407836914
    - params: *id005
      success_rate: 0.8666666746139526
      mean_cost: 52.88300704956055
    - params: *id006
      success_rate: 0.9666666388511658
      mean_cost: 37.421852111816406
    - params: *id007
      success_rate: 1.0
      mean_cost: 37.64236831665039
    - params: *id008
      success_rate: 0.9666666388511658
      mean_cost: 38.26277542114258
    - params: *id009
      success_rate: 1.0
      mean_cost: 38.478492736816406
    - params: *id010
      success_rate: 0.9666666388511658
      mean_cost: 43.88371276855469
    - params: *id011
      success_rate: 0.9333333373069763
      mean_cost: 37.734989166259766
    - params: *id012
      success_rate: 1.0
      mean_cost: 37.49774169921875
    - params: *id013
      success_rate: 0.8999999761581421
      mean_cost: 38.54665756225586
    - params: *id014
      success_rate: 0.8666666746139526
      mean_cost: 39.7161750793457
    - params: *id015
      success_rate: 0.9666666388511658
      mean_cost: 40.77720260620117
  16:
    config:
      controller:
        noise_std: 0.02
      update:
        temperature: 0.1
    success_rate: 0.699999988079071
    mean_cost: 79.50238800048828
    grid_results:
    - params: *id001
      success_rate: 0.6666666865348816
      mean_cost: 78.16233825683594
    - params: *id002
      success_rate: 0.6333333253860474
      mean_cost: 78.15054321289062
    - params: *id003
      success_rate: 0.6000000238418579
      mean_cost: 80.43427276611328
    - params: *id004
      success_rate: 0.699999988079071
      mean_cost: 79.50238800048828
    - params: *id005
      success_rate: 0.0
      mean_cost: 125.30801391601562
    - params: *id006
      success_rate: 0.6000000238418579
      mean_cost: 81.21928405761719
    - params: *id007
      success_rate: 0.699999988079071
      mean_cost: 80.75452423095703
    - params: *id008
      success_rate: 0.6333333253860474
      mean_cost: 80.14623260498047
    - params: *id009
      success_rate: 0.5333333611488342
      mean_cost: 79.01136779785156
    - params: *id010
      success_rate: 0.10000000149011612
      mean_cost: 104.8840103149414
    - params: *id011
      success_rate: 0.5666666626930237
      mean_cost: 88.2340316772461
    - params: *id012
      success_rate: 0.5666666626930237
      mean_cost: 87.33194732666016
    - params: *id013
      success_rate: 0.6000000238418579
      mean_cost: 84.29499053955078
    - params: *id014
      success_rate: 0.4333333373069763
      mean_cost: 85.6640625
    - params: *id015
      success_rate: 0.20000000298023224
      mean_cost: 98.80409240722656
  8:
    config:
      controller:
        noise_std: 0.045
      update:
        temperature: 0.1
    success_rate: 0.0
    mean_cost: 212.49412536621094
    grid_results:
    - params: *id001
      success_rate: 0.0
      mean_cost: 225.84524536132812
    - params: *id002
      success_rate: 0.0
      mean_cost: 224.7547149658203
    - params: *id003
      success_rate: 0.0
      mean_cost: 220.96365356445312
    - params: *id004
      success_rate: 0.0
      mean_cost: 222.16189575195312
    - params: *id005
      success_rate: 0.0
      mean_cost: 234.4465789794922
    - params: *id006
      success_rate: 0.0
      mean_cost: 221.0029296875
    - params: *id007
      success_rate: 0.0
      mean_cost: 221.8185577392578
    - params: *id008
      success_rate: 0.0
      mean_cost: 216.04248046875
    - params: *id009
      success_rate: 0.0
      mean_cost: 215.52037048339844
    - params: *id010
      success_rate: 0.0
      mean_cost: 242.0709991455078
    - params: *id011
      success_rate: 0.0
      mean_cost: 219.97259521484375
    - params: *id012
      success_rate: 0.0
      mean_cost: 216.58177185058594
    - params: *id013
      success_rate: 0.0
      mean_cost: 212.88743591308594
    - params: *id014
      success_rate: 0.0
      mean_cost: 212.49412536621094
    - params: *id015
      success_rate: 0.0
      mean_cost: 242.39501953125
  4:
    config:
      controller:
        noise_std: 0.03
      update:
        temperature: 1.0
    success_rate: 0.06666667014360428
    mean_cost: 185.00897216796875
    grid_results:
    - params: *id001
      success_rate: 0.0
      mean_cost: 180.20352172851562
    - params: *id002
      success_rate: 0.0
      mean_cost: 179.73916625976562
    - params: *id003
      success_rate: 0.0
      mean_cost: 178.96888732910156
    - params: *id004
      success_rate: 0.0
      mean_cost: 176.39283752441406
    - params: *id005
      success_rate: 0.0
      mean_cost: 179.4659881591797
    - params: *id006
      success_rate: 0.0
      mean_cost: 180.99237060546875
    - params: *id007
      success_rate: 0.0
      mean_cost: 181.01080322265625
    - params: *id008
      success_rate: 0.0
      mean_cost: 179.57461547851562
    - params: *id009
      success_rate: 0.0
      mean_cost: 178.69876098632812
    - params: *id010
      success_rate: 0.06666667014360428
      mean_cost: 185.00897216796875
    - params: *id011
      success_rate: 0.0
      mean_cost: 180.27304077148438
    - params: *id012
      success_rate: 0.0
      mean_cost: 180.59735107421875
    - params: *id013
      success_rate: 0.0
      mean_cost: 178.05917358398438
    - params: *id014
      success_rate: 0.0
      mean_cost: 175.84713745117188
    - params: *id015
      success_rate: 0.0
      mean_cost: 188.00674438476562
  2:
    config:
      controller:
        noise_std: 0.045
      update:
        temperature: 0.03
    success_rate: 0.0
    mean_cost: 186.94015502929688
    grid_results:
    - params: *id001
      success_rate: 0.0
      mean_cost: 188.62684631347656
    - params: *id002
      success_rate: 0.0
      mean_cost: 188.30592346191406
    - params: *id003
      success_rate: 0.0
      mean_cost: 189.22093200683594
    - params: *id004
      success_rate: 0.0
      mean_cost: 190.60589599609375
    - params: *id005
      success_rate: 0.0
      mean_cost: 200.4106903076172
    - params: *id006
      success_rate: 0.0
      mean_cost: 188.35244750976562
    - params: *id007
      success_rate: 0.0
      mean_cost: 187.4499969482422
    - params: *id008
      success_rate: 0.0
      mean_cost: 188.34268188476562
    - params: *id009
      success_rate: 0.0
      mean_cost: 190.52536010742188
    - params: *id010
      success_rate: 0.0
      mean_cost: 205.58639526367188
    - params: *id011
      success_rate: 0.0
      mean_cost: 188.50233459472656
    - params: *id012
      success_rate: 0.0
      mean_cost: 187.3415985107422
    - params: *id013
      success_rate: 0.0
      mean_cost: 186.94015502929688
    - params: *id014
      success_rate: 0.0
      mean_cost: 188.54856872558594
    - params: *id015
      success_rate: 0.0
      mean_cost: 206.9813690185547
wall_s: 805.8
