# The speed table's cost (speed_table_cost.yaml) with the default grid's crowd, DS-RNN's, which
# ignores the robot (issue 6, session 17; docs/control.md): is the table what keeps the filter
# from cutting collisions by 80 % there?
# conav ablate --config configs/ablation/speed_table_cost_ignoring.yaml
policies: [v1, dsrnn, straight, guide]
filters: ["off", osqp, osqp_no_speed_table]
stops: ["off"]
humans: [10]
scenarios: [circle_crossing]
crowd_reacts: false
episodes: 200
batch: 50
seed: 0
workers: 2
human_source: truth
filter_variants:
  osqp:
    obstacle_margin_m: 0.35
  osqp_no_speed_table:
    obstacle_margin_m: 0.35
    speed_limits: []
output_dir: runs/ablation_speed_table_cost_ignoring
