# The run behind the README table (docs/control.md): the default grid with 200 episodes per cell
# (20 for the MPC, which costs ~10-15 ms per tick and episode), so that it finishes within an
# hour on two cores shared with other jobs. conav ablate --config configs/ablation/readme.yaml
policies: [straight, orca, mpc]
filters: ["off", osqp]
stops: ["off", "on"]
humans: [5, 10, 17]
scenarios: [circle_crossing, hospital_corridor]
episodes: 200
episodes_per_policy: {mpc: 20}
batch: 50
seed: 0
workers: 2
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
output_dir: runs/ablation_readme
