# The tuned parameters (srs-drake tune: the best trial of each method), as
# `method_settings` for a campaign file.
method_settings:
  rvg-plus:  # objective 2.2300
    - "reaction.attraction=0.3372216480780631"
    - "reaction.k_psi=2.8296416399885618"
    - "reaction.k_theta=2.402568717128095"
    - "reaction.rho=0.2122785919698005"
    - "rvg_plus.contact_horizon=0.32809573268363523"
  qp-vel:  # objective 0.2478
    - "qp.damper_gain=0.824230100118927"
    - "qp.influence_distance=0.5230975222462603"
    - "qp.null_gain=1.5996710023115677"
    - "qp.safety_distance=0.08514566027579193"
    - "qp.task_gain=1.439536430356549"
