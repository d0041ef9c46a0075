"""The balance section of a scenario (docs/model.md §14): which sensors and load estimator."""

from dataclasses import dataclass, field

from cdpr_drake.model.registry import bind_config_field, config_union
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
    tension_sensor: config_union("sensor") = field(default_factory=StrainGaugeSensor)
    encoder: config_union("sensor") = field(default_factory=QuantizedEncoder)
    accelerometer: config_union("sensor") = field(default_factory=Accelerometer)
    estimator: config_union("estimator") = field(default_factory=ForwardKinematicsPose)


for _name, _slot in (("tension_sensor", "sensor"), ("encoder", "sensor"),
                     ("accelerometer", "sensor"), ("estimator", "estimator")):
    bind_config_field(BalanceConfig, _name, _slot)
