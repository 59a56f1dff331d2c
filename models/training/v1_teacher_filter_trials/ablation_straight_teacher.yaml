policies: [v1]
filters: ["off", osqp]
stops: ["off"]
humans: [10]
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
stop:
  stop_distance_m: 0.20
  resume_distance_m: 0.15
  resume_ticks: 1
checkpoints:
  v1: runs/v1layer_imitate/policy.safetensors
output_dir: runs/ablation_teacher_filter_straight
