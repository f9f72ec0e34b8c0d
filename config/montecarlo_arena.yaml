# The arena study family (herding_montecarlo --scenario arena): random layouts on the paper
# group's table, every agent a Khepera IV robot, motion capture with noise and latency, walls.
# Units: metres, seconds. Why each value: docs/arena.md.
arena: [-1.44, 2.43, -0.95, 1.08]   # the table (about 14 ft x 7 ft); robots cannot leave it
placement_margin: 0.2     # flock, dogs and zones start this far inside the walls
zone_radius: [0.2, 0.3]   # each zone's radius, uniform
zone_count: [1, 2]        # zones per layout, uniform
goal_in_zone: 0.5         # probability that the goal is a zone's centre (else beyond a zone)
goal_beyond: 0.6          # ... this far past the zone's far edge, seen from the flock
flock_radius: 0.25        # sheep start within this disc around the flock centre
min_flock_zone_distance: 0.3    # every sheep starts at least this far outside every zone
min_sheep_separation: 0.15      # >= R_S
min_dog_separation: 0.3         # dogs face the flock: offset points 2 x (robot_radius + offset) apart keep bodies apart
min_dog_sheep_distance: 0.3
min_dog_zone_clearance: 0.05
speed_ratio: 1.0          # dog_max_speed = speed_ratio x sheep_max_speed
# Scenario keys: the robots as they are.
sheep_max_speed: 0.3      # m/s, a lab's usual cap
dog_mode: robot
sheep_mode: robot
max_acceleration: 2.0     # m/s^2 per wheel (assumed; see docs/hardware.md)
mocap_noise: 0.002        # m, pessimistic for Vicon
mocap_heading_noise: 0.01 # rad
mocap_latency: 0.03       # s, camera to controller
mocap_drop: 0.02
cmd_latency: 0.02         # s, controller to wheels (radio)
duration: 30.0
control_rate: 50.0
substeps: 5               # physics sub-steps per tick (robots on arcs, virtual sheep RK4)
# The predictive controller plans 5 s ahead on the table (10 blocks of 0.5 s, the same program
# size as the 1 s default; a tick takes 1.5-2 x as long, well inside 20 ms): runs here are
# decided over tens of seconds (docs/predictive.md).
predictive:
  block_time: 0.5
