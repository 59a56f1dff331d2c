# The diagram's stop and patient estimate as in sessions 3-6: the stop checks once per control tick
# with the paper's plain threshold, and the filter and the stop read the EKF's estimate alone.
# The baseline of docs/diagram.md's session 7 comparison:
# conav evaluate --engine drake --config configs/diagram/per_tick_stop.yaml --policy v1 --scenario circle_crossing --humans 5 --crowd-reacts yes --episodes 200 --seed 1000
stop_period_s: null
ekf_conservative_position: false
safety_stop:
  lookahead_s: 0.0
