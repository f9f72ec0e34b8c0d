# Monte Carlo benchmark scenario (herding_montecarlo). Every number of the study lives here.
# Units: metres, seconds. Why each value: README.md, section "The benchmark scenario".
model: {k_s: 0.3, k_g: 1.0, k_d: 0.08, r_s: 0.15}   # gains of the paper's Tables I-II
zone_radius: 0.3          # R_p; with R_S = 0.15 a dog can still hold a sheep (see README)
arena: [-2.1, 2.1, -2.1, 2.1]   # xmin, xmax, ymin, ymax where dogs start
flock_distance: [1.2, 1.6]      # flock centre's distance from the zone centre at t = 0
flock_radius: 0.35              # sheep start within this disc around the flock centre
min_sheep_separation: 0.15      # >= R_S: closer sheep repel violently
min_dog_sheep_distance: 0.3     # dogs start at least this far from every sheep
min_dog_zone_clearance: 0.05    # dogs start at least this far outside every zone
transit_goal_distance: 2.0      # transit: goal this far beyond the zone, on the flock's side
two_zones_separation: 1.2       # two-zones: zone A midway, zone B (goal) this far from A
duration: 20.0
control_rate: 50.0        # Hz, zero-order hold, as the robots run
substeps: 10              # RK4 sub-steps of the sheep per control tick
p1: auto                  # chosen from the initial state by eq:condition_on_p1/p2
p2: auto
gamma: 5.0                # collision rows: hd + gamma h >= 0
dog_max_speed: null       # paper: no actuator limits; practical: see issue 5 / README
practical: {}             # PracticalSettings overrides for --controller practical, e.g.
#                           {nominal: guard, collision_form: squared, slack_penalty: 10}
