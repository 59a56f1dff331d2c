# Does the Joosse et al. speed table (0.4 m/s within 1.2 m of a human) make the filter safer or
# less safe in the fast world? The filter with and without it, 10 humans, scripted policies.
# conav ablate --config configs/ablation/speed_table.yaml
policies: [straight, orca]
filters: ["off", osqp, osqp_no_speed_table]
stops: ["off"]
humans: [10]
scenarios: [circle_crossing, hospital_corridor]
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
output_dir: runs/ablation_speed_table
