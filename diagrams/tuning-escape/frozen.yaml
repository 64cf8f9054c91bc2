# The tuned parameters (srs-drake tune: the best trial of each method), as
# `method_settings` for a campaign file.
method_settings:
  path-barrier:  # objective 0.3273
    - "barrier.approach_gain=8.179812324508498"
    - "barrier.horizon=0.7529694657408532"
    - "barrier.influence_distance=0.6056597810876065"
    - "barrier.safety_distance=0.04435861941890629"
    - "barrier.task_gain=5.813710160782913"
