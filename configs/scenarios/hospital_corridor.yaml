# A 22 m x 3.5 m hospital corridor with beds, chairs, a cart and standing/sitting people along the
# walls; 2-7 pedestrians walking both ways (Table 2).
kind: hospital_corridor
humans: 7
humans_min: 2
crowd:
  model: orca
  goal_change_chance: 0.0
observation:
  lidar: true
