trainer: dagger
expert_samples: 64
samples:
  64:
    config:
      controller:
        horizon: 30
        noise_std: 0.03
        init_mean: 0.0
        tail: zero
        action: mean
        include_mean: true
        include_best: true
        clip_samples: true
        seed: 0
      sampler:
        name: bspline
        num_knots: 5
        base:
          name: halton
          scramble: true
        degree: 3
      update:
        name: learned
        checkpoint: M64.safetensors
  32:
    config:
      controller:
        horizon: 30
        noise_std: 0.03
        init_mean: 0.0
        tail: zero
        action: mean
        include_mean: true
        include_best: true
        clip_samples: true
        seed: 0
      sampler:
        name: bspline
        num_knots: 5
        base:
          name: halton
          scramble: true
        degree: 3
      update:
        name: learned
        checkpoint: M32.safetensors
  16:
    config:
      controller:
        horizon: 30
        noise_std: 0.03
        init_mean: 0.0
        tail: zero
        action: mean
        include_mean: true
        include_best: true
        clip_samples: true
        seed: 0
      sampler:
        name: bspline
        num_knots: 5
        base:
          name: halton
          scramble: true
        degree: 3
      update:
        name: learned
        checkpoint: M16.safetensors
  8:
    config:
      controller:
        horizon: 30
        noise_std: 0.03
        init_mean: 0.0
        tail: zero
        action: mean
        include_mean: true
        include_best: true
        clip_samples: true
        seed: 0
      sampler:
        name: bspline
        num_knots: 5
        base:
          name: halton
          scramble: true
        degree: 3
      update:
        name: learned
        checkpoint: M8.safetensors
  4:
    config:
      controller:
        horizon: 30
        noise_std: 0.03
        init_mean: 0.0
        tail: zero
        action: mean
        include_mean: true
        include_best: true
        clip_samples: true
        seed: 0
      sampler:
        name: bspline
        num_knots: 5
        base:
          name: halton
          scramble: true
        degree: 3
      update:
        name: learned
        checkpoint: M4.safetensors
  2:
    config:
      controller:
        horizon: 30
        noise_std: 0.03
        init_mean: 0.0
        tail: zero
        action: mean
        include_mean: true
        include_best: true
        clip_samples: true
        seed: 0
      sampler:
        name: bspline
        num_knots: 5
        base:
          name: halton
          scramble: true
        degree: 3
      update:
        name: learned
        checkpoint: M2.safetensors
