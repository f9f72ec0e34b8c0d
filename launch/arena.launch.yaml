# The real arena: dog_controller with its params file (robots and Vicon are yours).
#   ros2 launch herding_ros arena.launch.yaml [namespace:=arena1] [params_file:=...]
launch:
- arg: {name: namespace, default: ''}
- arg: {name: params_file, default: $(find-pkg-share herding_ros)/config/dog_controller.yaml}
- node:
    pkg: herding_ros
    exec: dog_controller
    name: dog_controller
    namespace: $(var namespace)
    param:
    - {from: $(var params_file)}
