# Practical controller with the core ring in the zone nearest the flock (core_zone: nearest,
# default first). Stack after experiments/speed_limited.yaml.
practical: {core_zone: nearest}
