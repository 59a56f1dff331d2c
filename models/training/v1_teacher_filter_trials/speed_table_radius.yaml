policies: [v1, v1_ppo]
filters: ["off", osqp, osqp_09, osqp_06]
stops: ["off"]
humans: [10]
scenarios: [circle_crossing]
crowd_reacts: true
episodes: 100
batch: 50
seed: 0
workers: 2
human_source: truth
filter_variants:
  osqp:
    obstacle_margin_m: 0.35
  osqp_09:
    obstacle_margin_m: 0.35
    speed_limits: [{within_m: 0.9, max_speed_mps: 0.4}]
  osqp_06:
    obstacle_margin_m: 0.35
    speed_limits: [{within_m: 0.6, max_speed_mps: 0.4}]
output_dir: /tmp/s17/abl_st
