"""The Drake blocks of the wind-tunnel suspension, one LeafSystem per module.

Model blocks (TemplateSystems: float, AutoDiffXd; plant and drives also Expression):
AircraftPlant, DriveUnits, ElasticWires, WindLoad. Control blocks: TensionOptimizer,
PdFeedforwardController, PdController, DesiredTrajectorySource, JointSpaceReference. Fault
blocks (the ``fault`` slot): FaultSwitch, EncoderFaultBlock, TensionSensorFaultBlock. The
balance's blocks (docs/model.md §14): StrainGauges, Encoders, IdealSensor, AeroLoadEstimator.

Names are imported from their modules on first use, so that importing one block
(or a config dataclass next to it) does not import every other block.
"""

import importlib

_WHERE = {
    "AircraftPlant": "aircraft", "AircraftPlant_": "aircraft", "aircraft_state_vector": "aircraft",
    "DriveUnits": "drives", "DriveUnits_": "drives",
    "ElasticWires": "wires", "ElasticWires_": "wires",
    "WindLoad": "wind", "WindLoad_": "wind",
    "TensionOptimizer": "tension_optimizer",
    "PdFeedforwardController": "controller", "PdController": "controller",
    "DesiredTrajectorySource": "reference", "JointSpaceReference": "reference",
    "FaultSwitch": "faults", "EncoderFaultBlock": "faults", "TensionSensorFaultBlock": "faults",
    "StrainGauges": "sensors", "Encoders": "sensors", "IdealSensor": "sensors",
    "AeroLoadEstimator": "load_estimator",
}

__all__ = list(_WHERE)


def __getattr__(name):
    if name in _WHERE:
        return getattr(importlib.import_module(f"cdpr_drake.systems.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'cdpr_drake.systems' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
