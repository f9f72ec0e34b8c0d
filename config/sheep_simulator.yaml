# sheep_simulator parameters: drive the three sheep robots of the default arena.
/**:
  ros__parameters:
    mode: robot
    sheep_names: [sheep1, sheep2, sheep3]
    dog_names: [dog1, dog2]
    goal: [0.5, 0.05]
    sheep_max_speed: 0.3
    max_linear_speed: 0.3
    robot_radius: 0.07
    sheep_reach_margin: 0.06         # m: a sheep robot does not drive into a body within 2 x 0.07 + this
    start_enabled: false             # hold the sheep robots still until herding_ctl enable
