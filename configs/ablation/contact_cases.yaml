# The contact rows' three patient cases (issue 6, session 4): the filter with all three (the
# default: gait velocity, a patient who pauses over the tick, a patient led by the handle) against
# the gait-velocity row alone, with and without the speed table, for v1_ppo (the V1 of sessions
# 3-14, whose runs docs/ablation_contact_cases holds) on circle crossing with humans who react to the robot, 200 episodes per cell.
# conav ablate --config configs/ablation/contact_cases.yaml
policies: [v1_ppo]
filters: ["off", osqp, osqp_gait_only, osqp_no_speed_table]
stops: ["off", "on"]
humans: [5, 10, 17]
scenarios: [circle_crossing]
crowd_reacts: true
episodes: 200
batch: 50
seed: 0
workers: 1
human_source: truth
filter_variants:
  osqp:
    obstacle_margin_m: 0.35
  osqp_gait_only:
    obstacle_margin_m: 0.35
    contact_pause_decay: null
    contact_led_decay: null
  osqp_no_speed_table:
    obstacle_margin_m: 0.35
    speed_limits: []
stop:
  stop_distance_m: 0.20   # the paper's 0.25 m rule with a 5 cm margin (see control/ablation.py)
  resume_distance_m: 0.15
  resume_ticks: 1
output_dir: runs/ablation_contact_cases
