# The learned policies in the safety-layer ablation (issue 6): V1 (session 15's contact-weighted
# imitation), the V1 of sessions 3-14 (v1_ppo: imitation, then PPO), V1 reading the hands-handle
# offset (v1_offset, session 11), V1 fine-tuned for the layer (v1_deploy, session 9) and the DS-RNN
# baseline beside the scripted arms, on circle crossing with humans who react to the robot (the
# crowd the shipped checkpoints were trained with), 200 episodes per cell (20 for the MPC).
# conav ablate --config configs/ablation/learned.yaml
policies: [v1, v1_ppo, v1_offset, v1_deploy, dsrnn, orca, straight, mpc]
filters: ["off", osqp]
stops: ["off", "on"]
humans: [5, 10, 17]
scenarios: [circle_crossing]
crowd_reacts: true
episodes: 200
episodes_per_policy: {mpc: 20}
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
mpc:
  obstacle_margin_m: 0.35
output_dir: runs/ablation_learned
