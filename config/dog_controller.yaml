# dog_controller parameters for the paper group's table (ros2 run/launch --params-file).
# Every name is documented in docs/nodes.md and docs/vocabulary.md; a misspelled one stops
# the node with a message naming it.
/**:
  ros__parameters:
    sheep_names: [sheep1, sheep2, sheep3]
    dog_names: [dog1, dog2]
    pose_topic: "/vicon/{name}/{name}"    # relative ("vicon/{name}/{name}") to follow a namespace
    pose_type: PoseStamped
    cmd_vel_topic: "/{name}/cmd_vel"      # quoted: a template that starts with { is YAML's mapping
    cmd_vel_type: Twist                   # TwistStamped for Jazzy's diff_drive_controller
    frame_id: map                         # the poses' and markers' frame (ros2-vicon-receiver)
    controller: practical
    dog_max_speed: 0.3                    # m/s, the controller's cap on each dog
    max_linear_speed: 0.3                 # m/s, the robot's cap on v
    max_angular_speed: 4.0                # rad/s
    control_rate: 20.0                    # Hz
    zones: [0.5, 0.05, 0.3]               # flat [x, y, r, ...]
    goal: [0.5, 0.05]
    sheep_mode: robot                     # the sheep are Khepera robots too
    arena: [-1.44, 2.43, -0.95, 1.08]
    collision_margin: 0.06                # m: (50 ms latency + one 50 ms tick) x (0.3 + 0.3 m/s)
    robot_radius: 0.07                    # m, Khepera IV body
    dog_separation: 0.32                  # m: 2 x (0.07 + 0.06) bodies + (50 ms + 50 ms) x 2 x 0.3 m/s
    start_enabled: false                  # call ~/enable with true once everyone is ready
    practical:
      zone_margin: 0.05
      core_zone: goal                     # guard the zone on the flock's way to its goal (docs/arena.md)
    predictive:                           # used with controller: predictive
      block_time: 0.5                     # s: a 5 s horizon on the table; at 50 Hz it can overrun (docs/predictive.md)
