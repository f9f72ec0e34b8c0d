# Practical controller with its core ring moved to the zone boundary facing the flock
# (core_shift 1.0, default 0.0); stack after config/montecarlo_speed_limited.yaml (README, issue 5).
practical: {core_shift: 1.0}
