# Practical controller with the core ring in the zone nearest the flock (the default before
# core_zone: 'first'); stack after config/montecarlo_speed_limited.yaml (README, issue 5).
practical: {core_zone: nearest}
