# The run behind the README table (docs/control.md): the default grid with 200 episodes per cell
# (50 for the MPC, which costs ~10 ms per tick and episode), so that it finishes in well under an
# hour on two shared cores. conav ablate --config configs/ablation/readme.yaml
policies: [straight, orca, mpc]
filters: ["off", osqp, osqp_no_speed_table]
stops: ["off", "on"]
humans: [5, 10, 17]
scenarios: [circle_crossing, hospital_corridor]
episodes: 200
episodes_per_policy: {mpc: 50}
batch: 50
seed: 0
workers: 2
human_source: truth
# The fast world counts d_o < 0.3 m as a static collision (Eq. 6), so the static margins are 0.35 m.
filter_variants:
  osqp:               # SafetyFilterConfig defaults otherwise (Joosse speed table: 0.4 m/s within 1.2 m)
    obstacle_margin_m: 0.35
  osqp_no_speed_table:  # the same without the Joosse cap: is slowing near people safer here?
    obstacle_margin_m: 0.35
    speed_limits: []
stop:
  stop_distance_m: 0.20   # the paper's 0.25 m rule with a 5 cm margin (see control/ablation.py)
  resume_distance_m: 0.15
  resume_ticks: 1
mpc:
  obstacle_margin_m: 0.35
checkpoints:
  v1: models/policies/v1.safetensors
  v2: models/policies/v2.safetensors
  dsrnn: models/policies/dsrnn.safetensors
output_dir: runs/ablation_readme
