# The collision barrier's gain gamma raised from 5 to 20 (docs/predictive.md, "Where it still
# loses"): the collision row lets a dog close on a sheep at up to gamma x (distance - R), so at
# gamma = 5 a dog in front of a sheep charging at 3 m/s must give way from 0.6 m out; at 20 it
# may hold its ground until 0.15 m. Stack after experiments/speed_limited.yaml.
gamma: 20.0
