# How much of the filter's success cost for the learned V1 (v1, and v1_ppo, the V1 of sessions
# 3-14) is the Joosse speed table (0.4 m/s within 1.2 m of a person) rather than the collision and
# contact rows (issue 6, session 3).
# conav ablate --config configs/ablation/learned_speed_table.yaml
policies: [v1, v1_ppo]
filters: ["off", osqp, osqp_no_speed_table]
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
  osqp_no_speed_table:
    obstacle_margin_m: 0.35
    speed_limits: []
output_dir: runs/ablation_learned_speed_table
