# The recovery study family (herding_montecarlo --scenario recovery): the arena table and its
# robots, but the sheep start inside a protected zone (a late enable, a breach) and the dogs
# must bring every one out within recovery_limit, then hold them out. Units: metres, seconds.
# Why each value: docs/arena.md ("Recovery").
arena: [-1.44, 2.43, -0.95, 1.08]   # the table (about 14 ft x 7 ft); robots cannot leave it
placement_margin: 0.2     # zone and dogs start this far inside the walls
zone_radius: [0.25, 0.3]  # the one zone's radius, uniform: room for two sheep robots inside
inside_margin: 0.1        # every sheep (its centre and offset point) starts at least this far inside the edge
goal_in_zone: 0.5         # probability that the goal is the zone's centre (the sheep want back in)
goal_beyond: 0.6          # ... else this far past the zone's edge, on the far side from the dogs
min_sheep_separation: 0.15      # >= R_S (and two bodies)
dog_distance: [1.0, 2.0]  # each dog starts this far from the flock's centre, uniform
min_dog_separation: 0.3
min_dog_zone_clearance: 0.05
speed_ratio: 1.0          # dog_max_speed = speed_ratio x sheep_max_speed
# Scenario keys: the robots as they are (as the arena family).
sheep_max_speed: 0.3
dog_mode: robot
sheep_mode: robot
max_acceleration: 2.0
mocap_noise: 0.002
mocap_heading_noise: 0.01
mocap_latency: 0.03
mocap_drop: 0.02
cmd_latency: 0.02
duration: 25.0
control_rate: 20.0        # the rate the paper's group drove its robots at
substeps: 5
recovery_limit: 15.0      # s: every sheep out by then, and held until the end
predictive:
  block_time: 0.5
