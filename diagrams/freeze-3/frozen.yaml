# The path barrier as frozen for its third final judgement (freeze 3; docs/benchmark.md):
# freeze 2 (diagrams/freeze-2/frozen.yaml: the arm-angle plan with free_return, freeze 1's
# five tuned parameters, a braking share of 0.1) and a hidden depth of 0.05 m, the
# obstacle's radius: a link behind a perceived point along the camera's ray counts as up
# to 5 cm closer (the camera sees the obstacle's near side only). Designed on the design
# draws (docs/methods.md: diagrams/design-barrier-4/). As `method_settings` for a
# campaign file.
method_settings:
  path-barrier:
    - "barrier.approach_gain=9.348386697927907"
    - "barrier.horizon=0.11407423275046391"
    - "barrier.influence_distance=0.380836827130399"
    - "barrier.safety_distance=0.06467305680931962"
    - "barrier.task_gain=5.058551264312509"
    - "barrier.braking_share=0.1"
    - "barrier.hidden_depth=0.05"
