# The full safety-layer ablation of issue 6: conav ablate --config configs/ablation/default.yaml
# The learned arms run the shipped models (models/policies/); a `checkpoints:` block, e.g.
# `checkpoints: {v1: runs/my_v1/policy.safetensors}`, runs others. The MPC costs ~10 ms per tick:
# at 500 episodes per cell its cells are most of the run (`--episodes-per-policy mpc=100`
# shortens them). The crowd steps aside for the robot and patient, as the shipped policies were
# trained and the Drake diagram runs; `--crowd-reacts no` gives DS-RNN's crowd, which walks into
# a base held within 0.25 m of its patient (docs/control.md, session 18).
policies: [v1, v1_deploy, v1_layer, v2, dsrnn, mpc, orca, straight]
filters: ["off", osqp]
stops: ["off", "on"]
humans: [5, 10, 17]
scenarios: [circle_crossing, hospital_corridor]
episodes: 500
episodes_per_policy: {}
batch: 50
seed: 0
workers: 2
crowd_reacts: true
human_source: truth
# The fast world counts d_o < 0.3 m as a static collision (Eq. 6), so the static margins are 0.35 m.
filter_variants:
  osqp:               # SafetyFilterConfig defaults otherwise (Joosse speed table: 0.4 m/s within 1.2 m)
    obstacle_margin_m: 0.35
stop:
  stop_distance_m: 0.20   # the paper's 0.25 m rule with a 5 cm margin (see control/ablation.py)
  resume_distance_m: 0.15
  resume_ticks: 1
mpc:
  obstacle_margin_m: 0.35
output_dir: runs/ablation
