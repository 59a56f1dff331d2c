# The shipped V2 in Table 2's ward (furniture among crossing humans who react to the robot) with
# and without the safety layer (issue 6, session 5): the filter's static rows use the map's edges
# with the reward's 0.3 m static distance + 0.05 m. 200 episodes per cell.
# conav ablate --config configs/ablation/learned_v2.yaml
policies: [v2]
filters: ["off", osqp, osqp_no_speed_table]
stops: ["off", "on"]
humans: [5, 10]
scenarios: [ward_crossing]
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
stop:
  stop_distance_m: 0.20   # the paper's 0.25 m rule with a 5 cm margin (see control/ablation.py)
  resume_distance_m: 0.15
  resume_ticks: 1
output_dir: runs/ablation_learned_v2
