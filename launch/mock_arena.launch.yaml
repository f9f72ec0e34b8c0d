# A mock arena: simulated robots and motion capture, the sheep robots' driver, the controller.
#   ros2 launch herding_ros mock_arena.launch.yaml [namespace:=arena1]
launch:
- arg: {name: namespace, default: ''}
- node:
    pkg: herding_ros
    exec: mock_vicon
    name: mock_vicon
    namespace: $(var namespace)
    param:
    - {from: $(find-pkg-share herding_ros)/config/mock_vicon.yaml}
- node:
    pkg: herding_ros
    exec: sheep_simulator
    name: sheep_simulator
    namespace: $(var namespace)
    param:
    - {from: $(find-pkg-share herding_ros)/config/sheep_simulator.yaml}
- node:
    pkg: herding_ros
    exec: dog_controller
    name: dog_controller
    namespace: $(var namespace)
    param:
    - {from: $(find-pkg-share herding_ros)/config/dog_controller.yaml}
    - {name: start_enabled, value: true}
