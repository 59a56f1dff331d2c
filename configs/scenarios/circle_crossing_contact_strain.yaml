# Circle crossing with the contact strain term (not in the paper; RewardConfig): a running step that
# leaves the handle more than 0.10 m from the patient's hands costs 5 per metre beyond it. Used to
# fine-tune V1 in session 8 (docs/policy.md); evaluation uses the paper's reward either way.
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
  contact_strain_factor: 5.0
  contact_strain_distance_m: 0.10
