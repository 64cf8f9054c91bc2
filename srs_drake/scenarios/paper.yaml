# The paper's four experiments (section V, Fig. 8 and 9) at its parameters: D_max 0.8 m,
# rho 0.25 m, k_theta 1, RVG every 120 ms, vOTG every 1 ms, lambda = 0 (eq. (9) as
# printed). A 5 cm sphere (a hand) comes at 0.3 m/s and parks on the arm's point at the
# task pose for 3 s (a harder, longer approach than the paper's figure shows); the
# no-avoidance baseline then collides.
# Task pose q = (0, 0.6, 0, -1.6, 0, 0.9, 0): S (0, 0, 0.36), E (0.237, 0, 0.707),
# W (0.561, 0, 0.471), T (0.566, 0, 0.345); the arm plane is y = 0.

tip:
  description: "Exp. 1: the obstacle approaches the tip; the tip moves away (RV_T)."
  duration: 6.0
  obstacle:
    radius: 0.05
    waypoints:
      - [0.0, 0.566, 0.65, 0.345]
      - [0.3, 0.566, 0.65, 0.345]
      - [2.467, 0.566, 0.0, 0.345]

wrist:
  description: "Exp. 2: the obstacle comes down onto the wrist in the arm plane; the tool turns first, then the tip moves."
  duration: 6.0
  obstacle:
    radius: 0.05
    waypoints:
      - [0.0, 0.561, 0.0, 1.071]
      - [0.3, 0.561, 0.0, 1.071]
      - [2.3, 0.561, 0.0, 0.471]

elbow:
  description: "Exp. 3: the obstacle comes across the arm plane onto the elbow; mostly the arm angle changes."
  duration: 6.0
  obstacle:
    radius: 0.05
    waypoints:
      - [0.0, 0.237, 0.65, 0.707]
      - [0.3, 0.237, 0.65, 0.707]
      - [2.467, 0.237, 0.0, 0.707]

minor-risk:
  description: "Exp. 4: the obstacle passes 13 cm beside the elbow; Gamma = {arm} swings the arm plane, tip pose unchanged."
  duration: 4.0
  obstacle:
    radius: 0.05
    waypoints:
      - [0.0, 0.237, 0.13, 1.15]
      - [0.3, 0.237, 0.13, 1.15]
      - [2.967, 0.237, 0.13, 0.35]
  reaction:
    modes: [arm]
