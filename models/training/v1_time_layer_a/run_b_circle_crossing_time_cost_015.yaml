# Circle crossing where every running step costs 0.15 (not in the paper; RewardConfig.time_cost_per_step):
# Eq. 5 pays the same progress for a slow walk as for a quick one, so PPO behind the safety filter's
# speed table has little reason to keep out of its 0.4 m/s zone. Used to fine-tune V1 in session 18
# (docs/control.md); evaluation uses circle_crossing.yaml either way.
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
reward:
  time_cost_per_step: 0.15
