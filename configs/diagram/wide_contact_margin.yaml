# The diagram with the filter keeping the estimated handle-patient distance 0.06 m inside the
# 0.25 m contact distance (the EKF's in-loop position error) instead of 0.02 m (docs/diagram.md).
# Measured in session 5, with the stop of configs/diagram/per_tick_stop.yaml (copy its two
# fields here to reproduce that run):
# conav evaluate --engine drake --config configs/diagram/wide_contact_margin.yaml --policy v1 --scenario circle_crossing --humans 5 --crowd-reacts yes --episodes 100 --seed 1000
filter_contact_margin_m: 0.06
