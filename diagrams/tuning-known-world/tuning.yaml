# `srs-drake tune diagrams/tuning-known-world/tuning.yaml --out diagrams/tuning-known-world`:
# rvg-plus and NEO with the known world (draws.yaml) searched as they were without it: the
# same budget (trials x draws single-draw runs each) on the draws of
# tuning-draws.yaml, by Optuna's TPE sampler, on an objective fixed before the search
# (collisions first, then the median peak tip deviation). The ranges bracket each
# method's defaults: the paper's RVG values and NEO's published example.
campaign: draws.yaml  # tuning-draws.yaml with the known world on
trials: 16
draws: 10
sampler_seed: 7
methods:
  rvg-plus:
    reaction.rho: [0.15, 0.45]          # m (paper 0.25)
    reaction.k_psi: [0.5, 3.0]          # rad/m (1)
    reaction.k_theta: [0.3, 3.0]        # rad/m^2 (paper 1)
    reaction.attraction: [0.05, 0.4]    # (0.2)
    rvg_plus.contact_horizon: [0.1, 0.6]  # s (0.3)
  qp-vel:
    qp.influence_distance: [0.2, 0.8]   # d_i, m (NEO 0.3)
    qp.safety_distance: [0.02, 0.15]    # d_s, m (NEO 0.05)
    qp.damper_gain: [0.5, 5.0]          # xi, m/s (NEO 1)
    qp.task_gain: [0.5, 4.0]            # 1/s (2)
    qp.null_gain: [0.2, 3.0]            # 1/s (1)
