# The diagram's stop as in sessions 3-6: it checks once per control tick with the plain threshold
# (no look-ahead). The baseline of docs/diagram.md's session 7 comparison:
# conav evaluate --engine drake --config configs/diagram/per_tick_stop.yaml --policy v1 --scenario circle_crossing --humans 5 --crowd-reacts yes --episodes 200 --seed 1000
stop_period_s: null
safety_stop:
  lookahead_s: 0.0
