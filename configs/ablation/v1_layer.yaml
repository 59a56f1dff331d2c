# V1 fine-tuned for the safety layer (v1_layer, session 18: PPO with a time cost of 0.05 per step,
# half its environments behind the OSQP filter) against the shipped V1 and v1_deploy, in the
# learned grid's setting (circle crossing, reacting crowd, seed 0): issue 6's "at most 2 points of
# success lost behind the filter" (docs/control.md, session 18).
# conav ablate --config configs/ablation/v1_layer.yaml
policies: [v1, v1_deploy, v1_layer]
filters: ["off", osqp]
stops: ["off", "on"]
humans: [5, 10, 17]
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
stop:
  stop_distance_m: 0.20   # the paper's 0.25 m rule with a 5 cm margin (see control/ablation.py)
  resume_distance_m: 0.15
  resume_ticks: 1
output_dir: runs/ablation_v1_layer
