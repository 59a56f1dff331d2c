# DS-RNN's circle crossing with the paper's co-navigation additions (Table 1: 5, 10 or 17 humans).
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
