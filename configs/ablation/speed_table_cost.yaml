# What the Joosse speed table (0.4 m/s within 1.2 m of a person) costs policies that succeed
# alone, privileged ones included (issue 6, session 17; docs/control.md): V1, the privileged guide
# (V1's imitation teacher) and patient_follow, alone and behind the filter, with and without the
# table, on circle crossing with 10 reacting humans.
# conav ablate --config configs/ablation/speed_table_cost.yaml
policies: [v1, guide, patient_follow, straight]
filters: ["off", osqp, osqp_no_speed_table]
stops: ["off"]
humans: [10]
scenarios: [circle_crossing]
crowd_reacts: true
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
output_dir: runs/ablation_speed_table_cost
