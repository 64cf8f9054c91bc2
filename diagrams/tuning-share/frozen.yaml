# The tuned parameters (srs-drake tune: the best trial of each method), as
# `method_settings` for a campaign file.
method_settings:
  path-barrier:  # objective 0.2732
    - "barrier.approach_gain=6.216612880637995"
    - "barrier.horizon=0.6343815478730818"
    - "barrier.influence_distance=0.6835366390780069"
    - "barrier.safety_distance=0.05342195980740755"
    - "barrier.task_gain=3.6382896753671528"
