"""The balance section of a scenario (docs/model.md §14): which sensors and load estimator."""

from dataclasses import dataclass

from cdpr_drake.model.registry import BlockConfig, slot_field
from cdpr_drake.systems.load_estimator import ForwardKinematicsPose
from cdpr_drake.systems.sensors import Accelerometer, QuantizedEncoder, StrainGaugeSensor

__all__ = ["BalanceConfig"]


@dataclass
class BalanceConfig:
    """The balance of a scenario (docs/model.md §14); off unless ``enabled``.

    ``tension_sensor``, ``encoder`` and ``accelerometer``: ``sensor``-slot configs, with an
    output ``measured_tension``, ``measured_angle`` and ``measured_acceleration`` (the last
    built only for an estimator with an input of that name); ``estimator``: an
    ``estimator``-slot config. The defaults are the realistic sensors of
    :class:`StrainGaugeSensor`, :class:`QuantizedEncoder` and :class:`Accelerometer` and the
    forward-kinematics pose.
    """

    enabled: bool = False
    tension_sensor: BlockConfig = slot_field("sensor", StrainGaugeSensor)
    encoder: BlockConfig = slot_field("sensor", QuantizedEncoder)
    accelerometer: BlockConfig = slot_field("sensor", Accelerometer)
    estimator: BlockConfig = slot_field("estimator", ForwardKinematicsPose)
