# Circle crossing where half the episodes cap the base's speed at 0.4-0.8 m/s (not in the paper;
# RobotConfig.slow_episode_probability): V1 trained at 1 m/s stalls 0.3 m short of the goal after
# the filter's 0.4 m/s approach near people. Used to fine-tune V1 in session 9 (docs/policy.md);
# evaluation uses circle_crossing.yaml either way.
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
robot:
  slow_episode_probability: 0.5
  slow_speed_mps: [0.4, 0.8]
