# Table 2's scene: DS-RNN's circle crossing inside a walled 15 m x 15 m hall with furniture standing
# about (SOADRL's static-obstacle protocol); 2-7 humans, who step aside for the robot and patient.
kind: ward_crossing
humans: 7
humans_min: 2
crowd:
  model: orca
  react_to_robot: true
ward_crossing:
  hall_half_size_m: 7.5
  beds: 1
  chairs: 2
  carts: 1
  standing_people: 1
  sitting_people: 1
  furniture_half_spread_m: 4.5
  furniture_gap_m: 1.0
observation:
  lidar: true
patient:
  model: coupled
