# mock_vicon parameters: the default arena's robots (two dogs, three sheep) and a Vicon-like
# motion capture (docs/hardware.md).
/**:
  ros__parameters:
    robot_names: [dog1, dog2, sheep1, sheep2, sheep3]
    initial_poses: [-0.9, 0.7, -0.6, -0.9, -0.6, 0.8, 2.06, 0.6, -2.9, 2.26, 0.35, -2.95, 2.01, 0.3, -2.9]
    mocap_rate: 100.0
    mocap_noise: 0.002
    mocap_heading_noise: 0.01
    mocap_latency: 0.03
    mocap_drop: 0.02
    wheel_base: 0.1054
    wheel_max_speed: 1.0
    arena: [-1.44, 2.43, -0.95, 1.08]
    robot_radius: 0.07               # m: bodies that touch, never overlap
    cmd_timeout: 0.5                 # s: a robot stops without commands (as a Khepera's own watchdog must)
