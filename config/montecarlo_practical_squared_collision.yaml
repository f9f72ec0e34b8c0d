# Study override (issue 5 comparison): the practical controller with the paper's squared
# Use after the speed-limited file: --config config/montecarlo_speed_limited.yaml --config THIS
# collision barrier |d|^2 - R^2 instead of |d| - R.
practical: {collision_form: squared}
