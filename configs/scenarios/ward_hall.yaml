# A free-form example: a hall with a nurses' station and two pillars; visitors cross between the
# waiting area and the wards while the robot walks a patient from the lift to the far door.
kind: free_form
humans: 6
crowd:
  model: social_force
free_form:
  obstacles:
    - segment: [[-8.0, -5.0], [8.0, -5.0]]
    - segment: [[8.0, 5.0], [-8.0, 5.0]]
    - box: [0.0, 1.5, 3.0, 1.2, 0.0]        # nurses' station
    - disc: [-3.5, -1.5, 0.3]               # pillars
    - disc: [3.5, -1.5, 0.3]
    - polygon: [[-8.0, 2.5], [-6.0, 2.5], [-6.0, 4.5], [-8.0, 4.5]]  # waiting-area benches
  human_spawn_regions:
    - {x_min: -7.5, y_min: -4.5, x_max: -5.0, y_max: 1.5}
  human_goal_regions:
    - {x_min: 5.0, y_min: -4.5, x_max: 7.5, y_max: 4.5}
  robot_start_region: {x_min: -7.0, y_min: -4.0, x_max: -6.0, y_max: -3.0}
  robot_goal_region: {x_min: 6.0, y_min: -1.0, x_max: 7.0, y_max: 0.0}
