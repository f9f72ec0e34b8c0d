"""herding_ros: noncooperative herding with control barrier functions (Grover et al.).

The core (this package minus ``nodes/``) is plain Python on numpy, casadi and
proxsuite; the ROS 2 nodes in ``herding_ros.nodes`` only convert messages.
"""

from herding_ros.barriers import (CustomBarrier, DogDogSeparation, DogSheepCollision, Pen,
                                  ProtectedZone)
from herding_ros.controller import ControlResult, HerdingController
from herding_ros.model import CoincidentAgentsError, SheepModel
from herding_ros.unicycle import offset_point, offset_point_command, unicycle_step

__all__ = [
    'CoincidentAgentsError', 'ControlResult', 'CustomBarrier', 'DogDogSeparation',
    'DogSheepCollision', 'HerdingController', 'Pen', 'ProtectedZone', 'SheepModel',
    'offset_point', 'offset_point_command', 'unicycle_step',
]
