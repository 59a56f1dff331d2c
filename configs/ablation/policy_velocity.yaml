# What the policy behind the safety layer observes as the robot's velocity (session 7): its own
# last command (policy_velocity: command, the default now) instead of the layer's output. The same
# cells as contact_cases.yaml (which pins the old "robot"), without the gait-only filter arm:
# the shipped V1 on circle crossing with humans who react to the robot, 200 episodes per cell.
# conav ablate --config configs/ablation/policy_velocity.yaml
policies: [v1]
filters: ["off", osqp, osqp_no_speed_table]
stops: ["off", "on"]
humans: [5, 10, 17]
scenarios: [circle_crossing]
crowd_reacts: true
episodes: 200
batch: 50
seed: 0
policy_velocity: command
workers: 1
human_source: truth
filter_variants:
  osqp:
    obstacle_margin_m: 0.35
  osqp_no_speed_table:
    obstacle_margin_m: 0.35
    speed_limits: []
stop:
  stop_distance_m: 0.20   # the paper's 0.25 m rule with a 5 cm margin (see control/ablation.py)
  resume_distance_m: 0.15
  resume_ticks: 1
checkpoints:
  v1: models/policies/v1.safetensors
output_dir: runs/ablation_policy_velocity
