# The path barrier as frozen for its fourth final judgement (freeze 4; docs/benchmark.md):
# freeze 3 (diagrams/freeze-3/frozen.yaml: freeze 1's five tuned parameters, a braking
# share of 0.1, a hidden depth of 0.05 m) with the late tier and a longer-sighted
# arm-angle plan: every obstacle row has a twin at the last moment's braking bound (half
# the acceleration box, gain 30 1/s, d_s 3 cm) at full weight, while the row itself
# (braking early) weighs 100 and trades against the tip's task; the plan scores the
# obstacle's paths 0.5 s ahead with the elbow's clearance capped at 0.25 m. Designed on
# the design draws only (docs/methods.md: diagrams/design-barrier-6/; a late share of 0.3
# was also tried there, on the fast set: the same collisions, median tip 0.296 m against
# 0.261 m at 0.5 and NEO's 0.273 m). As `method_settings` for a campaign file.
method_settings:
  path-barrier:
    - "barrier.approach_gain=9.348386697927907"
    - "barrier.horizon=0.11407423275046391"
    - "barrier.influence_distance=0.380836827130399"
    - "barrier.safety_distance=0.06467305680931962"
    - "barrier.task_gain=5.058551264312509"
    - "barrier.braking_share=0.1"
    - "barrier.hidden_depth=0.05"
    - "barrier.late_share=0.5"
    - "barrier.late_gain=30"
    - "barrier.late_safety_distance=0.03"
    - "barrier.plan_horizon=0.5"
    - "barrier.clear_enough=0.25"
    - "barrier.early_slack_cost=100"
