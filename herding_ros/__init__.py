"""herding_ros: noncooperative herding with control barrier functions (Grover et al.).

Layers, arrows pointing down only: ``nodes`` (rclpy) -> ``study`` -> ``sim`` ->
``control`` (controller kinds, registry) -> ``core`` (model, barriers, QP).
Everything but ``nodes`` is plain Python on numpy, casadi and proxsuite.
"""

from herding_ros.control.registry import KINDS, ControlSpec, make_policy
from herding_ros.core.barriers import (
    CustomBarrier,
    DogDogSeparation,
    DogSheepCollision,
    Pen,
    ProtectedZone,
)
from herding_ros.core.controller import HerdingController
from herding_ros.core.estimation import SheepModelEstimator
from herding_ros.core.model import CoincidentAgentsError, SheepModel
from herding_ros.core.planner import PredictiveSettings, RecedingHorizonPlanner
from herding_ros.core.result import ControlResult
from herding_ros.core.unicycle import offset_point, offset_point_command, unicycle_step
from herding_ros.sim.scenario import Scenario, default_arena, load_scenario
from herding_ros.sim.simulation import simulate

__all__ = [
    'KINDS',
    'CoincidentAgentsError',
    'ControlResult',
    'ControlSpec',
    'CustomBarrier',
    'DogDogSeparation',
    'DogSheepCollision',
    'HerdingController',
    'Pen',
    'PredictiveSettings',
    'ProtectedZone',
    'RecedingHorizonPlanner',
    'Scenario',
    'SheepModel',
    'SheepModelEstimator',
    'default_arena',
    'load_scenario',
    'make_policy',
    'offset_point',
    'offset_point_command',
    'simulate',
    'unicycle_step',
]
