# Practical controller with its core ring moved to the zone boundary facing the flock
# (core_shift 1.0, default 0.0). Stack after experiments/speed_limited.yaml.
practical: {core_shift: 1.0}
