# The path barrier as frozen for its second final judgement (freeze 2; docs/benchmark.md):
# the arm-angle plan with free_return (the defaults), freeze 1's five tuned parameters
# (diagrams/tuning-barrier/frozen.yaml: one tuning with NEO's budget) and a braking share of
# 0.1, designed on the design draws (docs/methods.md: diagrams/design-barrier/,
# design-barrier-2/, design-barrier-3/). As `method_settings` for a campaign file.
method_settings:
  path-barrier:
    - "barrier.approach_gain=9.348386697927907"
    - "barrier.horizon=0.11407423275046391"
    - "barrier.influence_distance=0.380836827130399"
    - "barrier.safety_distance=0.06467305680931962"
    - "barrier.task_gain=5.058551264312509"
    - "barrier.braking_share=0.1"
