# Monte Carlo study geometry (herding_montecarlo). Units: metres.
# Only what the study alone has lives here; every other key is a scenario key
# (k_s, gamma, dog_max_speed, practical, ...) whose default lives in the code's
# dataclasses, set here or with --config FILE / --set key=value to change it.
# Why each value: docs/study.md, "The benchmark scenario".
zone_radius: 0.3          # R_p; with R_S = 0.15 a dog can still hold a sheep
dog_area: [-2.1, 2.1, -2.1, 2.1]  # xmin, xmax, ymin, ymax where dogs start
arena: null               # the paper's families run on an unbounded plane: no walls
flock_distance: [1.2, 1.6]      # flock centre's distance from the zone centre at t = 0
flock_radius: 0.35              # sheep start within this disc around the flock centre
min_sheep_separation: 0.15      # >= R_S: closer sheep repel violently
min_dog_sheep_distance: 0.3     # dogs start at least this far from every sheep
min_dog_zone_clearance: 0.05    # dogs start at least this far outside every zone
transit_goal_distance: 2.0      # transit: goal this far beyond the zone, on the flock's side
two_zones_separation: 1.2       # two-zones: zone A midway, zone B (goal) this far from A
