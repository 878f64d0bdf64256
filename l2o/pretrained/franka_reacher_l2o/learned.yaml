trainer: dagger
expert_samples: 64
samples:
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
