# `srs-drake tune diagrams/tuning-share/tuning.yaml --out diagrams/tuning-share`: the path
# barrier with braking share 0.1 searched with the budget rvg-plus, NEO and freeze 1 had
# (16 trials x 10 draws, the same draws of tuning-draws.yaml, the same objective and
# sampler seed), over the five parameters and ranges freeze 1 was searched over.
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
