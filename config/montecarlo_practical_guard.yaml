# Study override (issue 5 comparison): the practical controller with guard points as nominal.
# Use after the speed-limited file: --config config/montecarlo_speed_limited.yaml --config THIS
practical: {nominal: guard}
