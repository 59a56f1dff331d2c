# Circle crossing where the policy observes the gait velocity through the Drake diagram EKF's
# measured lag (0.64 per tick; not in the paper; ObservationConfig.patient_velocity_lag_gain).
# V1 trained on the clean velocity brakes for a pause in the fast world but less often behind the
# diagram's EKF; white noise of the EKF's size in training lost the braking instead (docs/policy.md,
# session 15). Evaluate in the fast world with this file too, or with circle_crossing.yaml.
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
observation:
  patient_velocity_lag_gain: 0.64
