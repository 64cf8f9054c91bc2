# `srs-drake tune diagrams/tuning-barrier/tuning.yaml --out diagrams/tuning-barrier`: the path
# barrier searched with the budget rvg-plus and NEO had (16 trials x 10 draws, the same
# draws of tuning-draws.yaml, the same objective and sampler seed), five parameters as
# each of them had. The ranges bracket its defaults.
campaign: draws.yaml  # tuning-draws.yaml with methods [path-barrier]: the same draws
trials: 16
draws: 10
sampler_seed: 7
methods:
  path-barrier:
    barrier.safety_distance: [0.04, 0.15]     # d_s, m (0.09)
    barrier.influence_distance: [0.3, 0.8]    # d_i, m (0.5)
    barrier.approach_gain: [1.0, 10.0]        # gamma, 1/s (4)
    barrier.horizon: [0.1, 0.8]               # s (0.4)
    barrier.task_gain: [1.0, 6.0]             # 1/s (4)
