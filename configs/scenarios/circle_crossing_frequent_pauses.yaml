# Circle crossing where the patient pauses five times as often as the default (0.1 /s, not
# 0.02; not in the paper): every policy-only contact loss of V1 is a pause, and at the default
# rate PPO sees too few of them to learn to slow down and brake. An experiment of session 9
# (docs/policy.md); evaluation uses circle_crossing.yaml either way.
kind: circle_crossing
humans: 10
crowd:
  model: orca
  react_to_robot: false
circle_crossing:
  circle_radius_m: 6.0
  robot_min_travel_m: 6.0
patient:
  model: coupled
  stop_rate_per_s: 0.1
