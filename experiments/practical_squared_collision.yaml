# The paper's squared collision barrier |d|^2 - R^2 instead of |d| - R.
# Stack after experiments/speed_limited.yaml.
practical: {collision_form: squared}
