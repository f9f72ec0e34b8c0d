# Practical controller with guard points as nominal. Stack after experiments/speed_limited.yaml.
practical: {nominal: guard}
