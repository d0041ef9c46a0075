"""The robot as data: rig files (YAML) loaded into typed, validated SI dataclasses.

A rig file is read with :func:`pydrake.common.yaml.yaml_load_typed` into the
*schema* dataclasses (:class:`RigFile` and its parts), which mirror the YAML one
to one and may use millimetres. :func:`load_rig` then converts and validates
them into a :class:`Rig`, the SI, numpy-array form every other module uses.

Conventions (the whole library follows them):

* World frame W (the paper's OXYZ): z up, SI units. Gravity is a vector in W,
  (0, 0, -9.81) m/s^2 for the seed rig.
* Body frame B (the paper's O'X'Y'Z') is fixed to the aircraft, origin O'.
  Attachment points P_i, the centre of gravity C and the inertia tensor are
  expressed in B.
* ``Rig.inertia_origin`` is the inertia tensor **about O'**, expressed in B
  (the paper's I_o, Eq. 10, is taken to be about O': that is the point its
  Newton-Euler equations are written about). A rig file may give the tensor
  about C instead (``inertia_about: com``); the parallel-axis theorem converts.
* Drive i obeys Eq. 12, ``a_i theta_dd + c_i theta_d + r_i t_i = tau_i``, with
  theta the motor angle, growing when wire i is reeled in, and
  ``l0_i = l0_i(0) - r_i theta_i`` the unstretched length (Eq. 13).
  ``a = J_motor + J_winch / n^2``, ``c = c_motor + c_winch / n^2`` (the paper
  prints ``c_w / n``; friction torque reflects through a gear by 1/n^2 like
  inertia, and the seed rig gives the equivalent values directly so the two
  readings agree on it), ``r = r_winch / n``.
"""


import dataclasses
import difflib
import os
import typing
from dataclasses import dataclass, field
from importlib import resources
from typing import Optional

import numpy as np
from pydrake.common.yaml import yaml_load_typed

from cdpr_drake.model.bounds import RIG_BOUNDS, out_of_bounds
from cdpr_drake.model.yaml_text import YamlTextError, read_yaml_document

__all__ = [
    "RigError",
    "WireSpec",
    "WireProperties",
    "DriveProperties",
    "BodySpec",
    "PoseSpec",
    "RigFile",
    "Rig",
    "load_rig",
    "rig_from_file_data",
    "SEED_RIG_PATH",
]


class RigError(ValueError):
    """A rig file or rig description is invalid; the message names the field."""


# --------------------------------------------------------------------------
# Schema: what the YAML file holds, field for field.
# --------------------------------------------------------------------------


@dataclass
class WireProperties:
    """Elastic wire data. ``ea`` [N] is E*A; tensions in N; ``damping`` [N s/m]."""

    ea: Optional[float] = None
    t_min: Optional[float] = None
    t_max: Optional[float] = None
    damping: Optional[float] = None


@dataclass
class DriveProperties:
    """One motor-reducer-winch unit (Eq. 12). Inertias in kg m^2 on their own
    shafts, viscosities in N m s, winch radius in ``length_unit``, torques in N m
    at the motor shaft. ``reducer_ratio`` n is motor turns per winch turn."""

    motor_inertia: Optional[float] = None
    winch_inertia: Optional[float] = None
    motor_viscosity: Optional[float] = None
    winch_viscosity: Optional[float] = None
    winch_radius: Optional[float] = None
    reducer_ratio: Optional[float] = None
    torque_min: Optional[float] = None
    torque_max: Optional[float] = None


@dataclass
class WireSpec:
    """One wire: pulley exit point B_i (world) and attachment P_i (body), in
    ``length_unit``; optional per-wire overrides of the defaults."""

    name: str = ""
    pulley: list[float] = field(default_factory=list)
    attachment: list[float] = field(default_factory=list)
    wire: WireProperties = field(default_factory=WireProperties)
    drive: DriveProperties = field(default_factory=DriveProperties)


@dataclass
class BodySpec:
    """The suspended body. ``com`` in body frame (``length_unit``); ``inertia``
    3x3 in kg m^2, body frame, about the point ``inertia_about`` names:
    ``origin`` (O') or ``com``."""

    mass: Optional[float] = None
    com: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    inertia: list[list[float]] = field(default_factory=list)
    inertia_about: str = "origin"


@dataclass
class PoseSpec:
    """A pose: position of O' in world (``length_unit``), roll-pitch-yaw in rad
    (R = Rz(yaw) Ry(pitch) Rx(roll), Eq. 1)."""

    position: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class RigFile:
    """The root of a rig YAML file."""

    name: str = "rig"
    description: str = ""
    length_unit: str = "m"
    gravity: list[float] = field(default_factory=lambda: [0.0, 0.0, -9.81])  # m/s^2, never scaled
    body: BodySpec = field(default_factory=BodySpec)
    home: PoseSpec = field(default_factory=PoseSpec)
    wire_defaults: WireProperties = field(default_factory=WireProperties)
    drive_defaults: DriveProperties = field(default_factory=DriveProperties)
    wires: list[WireSpec] = field(default_factory=list)


# --------------------------------------------------------------------------
# The SI rig every other module uses.
# --------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Rig:
    """A validated cable robot in SI units. Arrays are read-only.

    Attributes (m = number of wires):
        name: rig name.
        pulleys: (m, 3) B_i in world [m].
        attachments: (m, 3) P_i in body frame [m].
        ea: (m,) wire axial stiffness E*A [N].
        t_min, t_max: (m,) admissible tension bounds [N].
        damping: (m,) wire damping [N s/m] (tension adds damping * l_dot when taut).
        a, c, r: (m,) Eq. 12 drive inertia [kg m^2], viscosity [N m s] and
            wire length per motor radian [m/rad].
        tau_min, tau_max: (m,) motor torque limits [N m].
        mass: [kg]; com: (3,) C in body frame [m];
        inertia_origin: (3, 3) inertia about O' in body frame [kg m^2];
        inertia_com: (3, 3) the same about C.
        gravity: (3,) in world [m/s^2].
        home_position: (3,) [m]; home_rpy: (3,) [rad].
        wire_names: tuple of m names.
    """

    name: str
    pulleys: np.ndarray
    attachments: np.ndarray
    ea: np.ndarray
    t_min: np.ndarray
    t_max: np.ndarray
    damping: np.ndarray
    a: np.ndarray
    c: np.ndarray
    r: np.ndarray
    tau_min: np.ndarray
    tau_max: np.ndarray
    mass: float
    com: np.ndarray
    inertia_origin: np.ndarray
    inertia_com: np.ndarray
    gravity: np.ndarray
    home_position: np.ndarray
    home_rpy: np.ndarray
    wire_names: tuple

    @property
    def num_wires(self) -> int:
        return self.pulleys.shape[0]

    @property
    def num_redundant(self) -> int:
        """Degree of redundancy m - 6 (dimension of lambda)."""
        return self.num_wires - 6

    def home_rotation(self) -> np.ndarray:
        from pydrake.math import RollPitchYaw

        return RollPitchYaw(self.home_rpy).ToRotationMatrix().matrix()

    def workspace_bounds(self) -> tuple:
        """``(lo, hi)`` (3,) each: a world box [m] that O' cannot leave while wires hold the
        body, the pulleys' bounding box grown on every side by the body's reach (the largest
        |P_i|, attachment to O') and by a tenth of the box's diagonal. A simulated body outside
        it has left the rig (a run stops there, see :func:`cdpr_drake.sim.simulate.run_diagram`)."""
        reach = float(np.max(np.linalg.norm(self.attachments, axis=1)))
        lo, hi = self.pulleys.min(axis=0), self.pulleys.max(axis=0)
        grow = reach + 0.1 * float(np.linalg.norm(hi - lo))
        return lo - grow, hi + grow

    def replace(self, **changes) -> "Rig":
        """A copy with some fields changed (re-validated); e.g. ``rig.replace(ea=...)``.

        The two inertia tensors are kept consistent by the parallel-axis theorem:
        changing ``mass``, ``com`` or ``inertia_origin`` recomputes ``inertia_com``
        (the tensor about O' is the one kept); changing only ``inertia_com``
        recomputes ``inertia_origin``. Giving both checks that they agree.
        """
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise RigError(f"Rig.replace: unknown field(s) {unknown}; the fields are "
                           f"{[f.name for f in dataclasses.fields(self)]}")
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        values.update(changes)
        for key, v in values.items():
            if key not in ("name", "mass", "wire_names"):
                values[key] = np.array(v, dtype=float)
        values["mass"] = float(values["mass"])
        values["wire_names"] = tuple(values["wire_names"])
        if values["com"].shape != (3,):
            raise RigError(f"Rig.replace: com has shape {values['com'].shape}; give 3 numbers [m]")
        mass, com = values["mass"], values["com"]
        if "inertia_com" in changes and "inertia_origin" not in changes:
            values["inertia_origin"] = _shift_inertia(values["inertia_com"], mass, com,
                                                      to_com=False)
        elif "inertia_com" in changes:
            expect = _shift_inertia(values["inertia_origin"], mass, com, to_com=True)
            if not np.allclose(expect, values["inertia_com"], rtol=1e-9, atol=1e-12):
                raise RigError("Rig.replace: inertia_origin and inertia_com disagree with the "
                               "parallel-axis theorem for this mass and com; give only one")
        elif {"mass", "com", "inertia_origin"} & set(changes):
            values["inertia_com"] = _shift_inertia(values["inertia_origin"], mass, com,
                                                   to_com=True)
        return _validated(Rig(**{k: _frozen(v) for k, v in values.items()}), "Rig.replace")


SEED_RIG_PATH = "wind_tunnel_8wire.yaml"

_LENGTH_SCALE = {"m": 1.0, "mm": 1e-3}


def load_rig(path: "Optional[str | os.PathLike]" = None) -> Rig:
    """Load a rig file; without a path, the paper's seed rig (Table 1, Section 6).

    Raises:
        RigError: the file does not exist, has an unknown key, or a value fails
            validation; the message names the field and the fix.
    """
    if path is None:
        ref = resources.files("cdpr_drake") / "data" / SEED_RIG_PATH
        with resources.as_file(ref) as p:
            return load_rig(p)
    try:
        path = os.fspath(path)
    except TypeError:
        raise RigError(f"rig path is {path!r}; pass the path of a rig YAML file (str or "
                       f"pathlib.Path) or call load_rig() for the seed rig") from None
    if not os.path.isfile(path):
        what = "is a directory, not a file" if os.path.isdir(path) else "does not exist"
        raise RigError(f"rig file {path!r} {what}; pass the path of a rig YAML file "
                       f"or call load_rig() for the seed rig")
    where = f"rig file {path!r}"
    try:
        text, raw = read_yaml_document(path, where)
    except YamlTextError as e:
        raise RigError(str(e)) from None
    _check_schema(raw, RigFile, "", where)
    try:
        data = yaml_load_typed(schema=RigFile, data=text)
    except (RuntimeError, AssertionError, KeyError, TypeError, ValueError) as e:
        raise RigError(f"{where}: {e}") from None
    return rig_from_file_data(data, source=path)


def _check_schema(raw, cls, path, where):
    """Walk raw YAML data against the schema dataclass ``cls``; raise a RigError
    naming the field for unknown keys (with a spelling suggestion) and values of
    the wrong kind, before Drake's loader gives a less specific message."""
    if raw is None and path == "":
        raise RigError(f"{where} is empty; it needs at least body and wires")
    if not isinstance(raw, dict):
        raise RigError(f"{where}: {path or 'the file'} is {raw!r}; it must be a mapping "
                       f"(key: value lines) of {cls.__name__}")
    hints = typing.get_type_hints(cls)
    for key, value in raw.items():
        name = f"{path}.{key}" if path else str(key)
        if key not in hints:
            close = difflib.get_close_matches(str(key), list(hints), n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise RigError(f"{where}: {name} is not a known key; {hint}the keys of "
                           f"{path or 'the top level'} are {sorted(hints)}")
        _check_value(value, hints[key], name, where)


def _check_value(value, hint, name, where):
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is typing.Union:  # Optional[X]
        if value is None:
            return
        hint = next(a for a in args if a is not type(None))
        origin, args = typing.get_origin(hint), typing.get_args(hint)
    if dataclasses.is_dataclass(hint):
        _check_schema(value, hint, name, where)
    elif hint is float:
        if isinstance(value, str):  # YAML 1.1 reads 1e5 (no dot) as a string; Drake accepts it
            try:
                float(value)
                return
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise RigError(f"{where}: {name} is {value!r}; give a number")
    elif hint is str:
        if not isinstance(value, str):
            raise RigError(f"{where}: {name} is {value!r}; give a string")
    elif origin is list:
        if not isinstance(value, list):
            raise RigError(f"{where}: {name} is {value!r}; give a list")
        for i, item in enumerate(value):
            _check_value(item, args[0], f"{name}[{i}]", where)


def rig_from_file_data(data: RigFile, source: str = "<rig>", *,
                       check_home_statics: bool = True) -> Rig:
    """Convert the schema dataclasses to a validated SI :class:`Rig`.

    Every number is checked against its range in :data:`cdpr_drake.model.bounds.RIG_BOUNDS`
    (``docs/input-bounds.md``), the lengths for a ``length_unit`` slip (:func:`_check_units`),
    and, with ``check_home_statics``, the rig must hold its body at the home pose with every
    wire within its tension and torque limits (:func:`check_home_statics`). Messages name
    the YAML field (``drive_defaults.torque_max``, ``wires[2].pulley``).
    """
    where = f"rig {source!r}"
    if data.length_unit not in _LENGTH_SCALE:
        raise RigError(f"{where}: length_unit is {data.length_unit!r}; use 'm' or 'mm'")
    s = _LENGTH_SCALE[data.length_unit]
    m = len(data.wires)
    if m < 7:
        raise RigError(f"{where}: wires lists {m} wires; a redundantly actuated 6-DOF rig "
                       f"needs at least 7")

    def bounded(value, name, key, scale=None):
        """Refuse a value outside its bound; lengths (``scale``) are in length_unit."""
        bound = RIG_BOUNDS[key]
        bad = out_of_bounds(np.asarray(value, float).tolist(),
                            bound if scale is None else _scaled(bound, 1.0 / scale))
        if bad is not None:
            shown = (f"{bad:g} {data.length_unit} (= {bad * scale:g} m)" if scale is not None
                     else f"{bad:g}")
            raise RigError(f"{where}: {name} has {shown}; it must lie in {bound.describe()}"
                           + (f" ({bound.why})" if bound.why else ""))

    def vec3(value, name, key=None, scale=None):
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            arr = np.empty(0)
        if arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise RigError(f"{where}: {name} is {value!r}; give 3 finite numbers [x, y, z]")
        if key is not None:
            bounded(arr, name, key, scale)
        return arr if scale is None else arr * scale

    optional = {"damping": 0.0, "winch_inertia": 0.0, "winch_viscosity": 0.0}

    def field_of(wire_i, group, key):
        """The YAML field wire i's ``group.key`` comes from, and its value."""
        own = getattr(getattr(data.wires[wire_i], group), key)
        if own is not None:
            return f"wires[{wire_i}].{group}.{key}", own
        default = getattr(data.wire_defaults if group == "wire" else data.drive_defaults, key)
        if default is not None:
            return f"{group}_defaults.{key}", default
        if key in optional:
            return f"{group}_defaults.{key}", optional[key]
        raise RigError(f"{where}: wires[{wire_i}].{group}.{key} is not set and "
                       f"{group}_defaults.{key} is missing; set one of them")

    if data.body.mass is None:
        raise RigError(f"{where}: body.mass is not set; give the body's mass in kg")
    bounded(float(data.body.mass), "body.mass", "body.mass")
    inertia = np.asarray(data.body.inertia, dtype=float)
    if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)):
        raise RigError(f"{where}: body.inertia is {data.body.inertia!r}; give a 3x3 list of "
                       f"rows of finite numbers [kg m^2]")
    raw_moments = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    if not raw_moments.max() <= RIG_BOUNDS["body.inertia"].hi:
        raise RigError(f"{where}: body.inertia has principal moments {raw_moments.tolist()} "
                       f"kg m^2; each must lie in {RIG_BOUNDS['body.inertia'].describe()}")
    attachments = np.array([vec3(w.attachment, f"wires[{i}].attachment")
                            for i, w in enumerate(data.wires)])
    _check_units(data, attachments * s, inertia, float(data.body.mass), where)

    names = [w.name or f"wire{i + 1}" for i, w in enumerate(data.wires)]
    if len(set(names)) != m:
        raise RigError(f"{where}: wire names {names} are not unique; give each wire its own name")
    fields = {}  # (group, key) -> (m,) values; names of their YAML fields alongside
    sources = {}
    for group, keys in (("wire", ("ea", "t_min", "t_max", "damping")),
                        ("drive", ("motor_inertia", "winch_inertia", "motor_viscosity",
                                   "winch_viscosity", "winch_radius", "reducer_ratio",
                                   "torque_min", "torque_max"))):
        for key in keys:
            values, origin = [], []
            for i in range(m):
                name, value = field_of(i, group, key)
                scale = s if key == "winch_radius" else None
                bounded(float(value), name, f"{group}.{key}", scale)
                values.append(float(value) * (scale or 1.0))
                origin.append(name)
            fields[key], sources[key] = np.array(values), origin
    for low, high, unit in (("t_min", "t_max", "N"), ("torque_min", "torque_max", "N m")):
        bad = np.flatnonzero(~(fields[low] < fields[high]))
        if bad.size:
            i = bad[0]
            raise RigError(f"{where}: wire {names[i]}: {sources[low][i]} = {fields[low][i]:g} "
                           f"{unit} is not below {sources[high][i]} = {fields[high][i]:g} "
                           f"{unit}; the lower limit must be below the upper one")
    bad = np.flatnonzero(fields["t_max"] > fields["ea"])
    if bad.size:
        i = bad[0]
        raise RigError(f"{where}: wire {names[i]}: {sources['t_max'][i]} = "
                       f"{fields['t_max'][i]:g} N exceeds {sources['ea'][i]} = "
                       f"{fields['ea'][i]:g} N, a strain over 100 %: Hooke's law (docs/model.md "
                       f"§6) does not hold there; check ea (E times the wire's cross-section)")
    n = fields["reducer_ratio"]
    a = fields["motor_inertia"] + fields["winch_inertia"] / n**2
    c = fields["motor_viscosity"] + fields["winch_viscosity"] / n**2
    r = fields["winch_radius"] / n

    body = data.body
    mass = float(body.mass)
    attach = np.array([vec3(w.attachment, f"wires[{i}].attachment", "wires[i].attachment", s)
                       for i, w in enumerate(data.wires)])
    pulleys = np.array([vec3(w.pulley, f"wires[{i}].pulley", "wires[i].pulley", s)
                        for i, w in enumerate(data.wires)])
    com = vec3(body.com, "body.com", "body.com", s)
    if not np.allclose(inertia, inertia.T, rtol=1e-9, atol=1e-12):
        raise RigError(f"{where}: body.inertia {inertia.tolist()} is not symmetric; an inertia "
                       f"tensor equals its transpose")
    if body.inertia_about == "origin":
        inertia_o = inertia
        inertia_c = _shift_inertia(inertia, mass, com, to_com=True)
    elif body.inertia_about == "com":
        inertia_c = inertia
        inertia_o = _shift_inertia(inertia, mass, com, to_com=False)
    else:
        raise RigError(f"{where}: body.inertia_about is {body.inertia_about!r}; use 'origin' "
                       f"(about O') or 'com' (about the centre of gravity)")
    moments = np.linalg.eigvalsh(0.5 * (inertia_c + inertia_c.T))
    if not moments.min() > 0:
        raise RigError(f"{where}: body.inertia (about {body.inertia_about}) gives principal "
                       f"moments {moments.tolist()} kg m^2 about the centre of gravity: not "
                       f"positive definite; check body.inertia, body.com and body.inertia_about")
    bound = RIG_BOUNDS["body.inertia"]
    if not (bound.holds(moments.min()) and bound.holds(moments.max())):
        raise RigError(f"{where}: body.inertia gives principal moments {moments.tolist()} "
                       f"kg m^2 about the centre of gravity; each must lie in "
                       f"{bound.describe()}")

    rig = Rig(
        name=data.name,
        pulleys=pulleys, attachments=attach,
        ea=fields["ea"], t_min=fields["t_min"], t_max=fields["t_max"],
        damping=fields["damping"],
        a=a, c=c, r=r, tau_min=fields["torque_min"], tau_max=fields["torque_max"],
        mass=mass, com=com, inertia_origin=inertia_o, inertia_com=inertia_c,
        gravity=vec3(data.gravity, "gravity", "gravity"),
        home_position=vec3(data.home.position, "home.position", "home.position", s),
        home_rpy=vec3(data.home.rpy, "home.rpy", "home.rpy"),
        wire_names=tuple(names),
    )
    rig = Rig(**{f.name: _frozen(getattr(rig, f.name)) for f in dataclasses.fields(rig)})
    rig = _validated(rig, where)
    if check_home_statics:
        check_home_statics_of(rig, where, sources)
    return rig


def _scaled(bound, factor):
    """``bound`` in other units (a length bound in length_unit)."""
    return dataclasses.replace(bound, lo=bound.lo * factor, hi=bound.hi * factor)


def _check_units(data: RigFile, attachments_m, inertia, mass, where) -> None:
    """A rig in millimetres without ``length_unit: mm`` (or in metres with it) puts its
    attachments 1000 times too far from O' (or too near) for the body's inertia: the body's
    reach (the farthest attachment) and its radius of gyration about O' (sqrt(I_max / mass),
    with I in kg m^2 whatever the unit) are within a factor 100 of each other for any body that
    carries its attachments (0.438 m and 0.19 m on the seed rig)."""
    reach = float(np.max(np.linalg.norm(attachments_m, axis=1)))
    moments = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    gyration = float(np.sqrt(max(moments.max(), 0.0) / mass))
    if not (reach > 0 and gyration > 0):
        return
    ratio = reach / gyration
    if ratio > 100.0 or ratio < 0.01:
        other = "mm" if ratio > 100.0 else "m"
        raise RigError(f"{where}: the attachments reach {reach:.4g} m from O' but the body's "
                       f"radius of gyration is {gyration:.3g} m (body.inertia, body.mass): the "
                       f"lengths look like they are in {other}, not "
                       f"{data.length_unit!r}; set length_unit: {other} (or fix "
                       f"body.inertia)")


def check_home_statics_of(rig: Rig, where: str = "rig", sources: Optional[dict] = None) -> None:
    """Raise RigError unless some wire tensions within the bounds of Eq. 20 at rest (the wire
    limits and the motor torques, :func:`cdpr_drake.model.tension.tension_bounds`) balance the
    body's weight at the home pose (docs/model.md §8.1). The message names the wires that
    miss their bounds at the least-violating distribution, and by how much (the margin
    [N] the best distribution lacks)."""
    from cdpr_drake.model.batch import feasibility_batch, wire_geometry_batch
    from cdpr_drake.model.tension import LeastViolationLp, tension_bounds

    R_home = rig.home_rotation()
    geo = wire_geometry_batch(rig, rig.home_position[None], R_home[None])
    if feasibility_batch(rig, geo).feasible[0]:
        return
    from cdpr_drake.model.batch import gravity_wrenches
    from cdpr_drake.model.kinematics import null_space_basis
    from cdpr_drake.model.tension import minimum_norm_tensions

    J = geo.J[0]
    eta, phi = tension_bounds(rig)
    T_bar = minimum_norm_tensions(J, gravity_wrenches(rig, R_home[None])[0])
    N = null_space_basis(J)
    inf = np.full(rig.num_wires, np.inf)
    lam, margin = LeastViolationLp(rig.num_wires, rig.num_redundant).solve(
        N, -inf, inf, eta - T_bar, phi - T_bar)
    T = T_bar + N @ lam
    miss = np.maximum(eta - T, T - phi)
    worst = [i for i in range(rig.num_wires) if miss[i] >= margin - 1e-6 * max(1.0, margin)]
    torque_bound = rig.tau_max / rig.r
    limits = []
    def source(key, i):
        return sources[key][i] if sources else key

    for i in worst:
        low = "t_min" if eta[i] == rig.t_min[i] else "torque_min"
        high = "t_max" if phi[i] == rig.t_max[i] else "torque_max"
        limits.append(f"{rig.wire_names[i]} ({T[i]:.4g} N against [{eta[i]:.4g}, {phi[i]:.4g}] N"
                      f" from {source(low, i)} and {source(high, i)}"
                      + (f": torque_max / (winch_radius / reducer_ratio) = "
                         f"{torque_bound[i]:.4g} N" if high == "torque_max" else "") + ")")
    raise RigError(f"{where}: the rig cannot hold its body at the home pose: no wire tensions "
                   f"within their limits balance its weight; the best distribution misses them "
                   f"by {margin:.4g} N on wire(s) {', '.join(limits)}. Move the pulleys or "
                   f"home.position, or change the wires' t_min/t_max or the drives' torque "
                   f"limits")


def _shift_inertia(inertia, mass, com, to_com):
    """Parallel-axis theorem between O' and C (both expressed in body frame)."""
    d = mass * (np.dot(com, com) * np.eye(3) - np.outer(com, com))
    return inertia - d if to_com else inertia + d


def _frozen(value):
    if isinstance(value, np.ndarray):
        value = value.copy()
        value.setflags(write=False)
    return value


def _validated(rig: Rig, where: str = "rig") -> Rig:
    for key in ("pulleys", "attachments"):
        arr = getattr(rig, key)
        if arr.ndim != 2 or arr.shape[1] != 3 or not np.all(np.isfinite(arr)):
            raise RigError(f"{where}: {key} has shape {arr.shape}; it needs one finite row "
                           f"[x, y, z] per wire")
    m = rig.num_wires
    if m < 7:
        raise RigError(f"{where}: the rig has {m} wires; a redundantly actuated 6-DOF rig "
                       f"needs at least 7")
    if rig.attachments.shape != (m, 3):
        raise RigError(f"{where}: attachments has shape {rig.attachments.shape}; pulleys has "
                       f"{rig.pulleys.shape}: give one attachment per pulley")
    names = rig.wire_names
    if len(names) != m:
        raise RigError(f"{where}: wire_names has {len(names)} names for {m} wires")
    if not (np.isfinite(rig.mass) and rig.mass > 0):
        raise RigError(f"{where}: body mass is {rig.mass}; it must be > 0 kg")
    for key, shape in (("com", (3,)), ("gravity", (3,)), ("home_position", (3,)),
                       ("home_rpy", (3,)), ("inertia_origin", (3, 3)), ("inertia_com", (3, 3))):
        arr = getattr(rig, key)
        if arr.shape != shape or not np.all(np.isfinite(arr)):
            raise RigError(f"{where}: {key} is {arr.tolist()}; it needs shape {shape}, finite")
    for key in ("ea", "t_min", "t_max", "damping", "a", "c", "r", "tau_min", "tau_max"):
        arr = getattr(rig, key)
        if arr.shape != (m,):
            raise RigError(f"{where}: {key} has shape {arr.shape}; it needs one value per wire ({m})")
        if not np.all(np.isfinite(arr)):
            raise RigError(f"{where}: {key} has a non-finite value {arr}")
    for key, what in (("ea", "wire EA [N], wire.ea or wire_defaults.ea"),
                      ("r", "winch radius / reducer ratio [m/rad]"),
                      ("a", "drive inertia a = motor_inertia + winch_inertia / n^2")):
        bad = np.flatnonzero(~(getattr(rig, key) > 0))
        if bad.size:
            i = bad[0]
            raise RigError(f"{where}: {key} ({what}) of wire {names[i]} is {getattr(rig, key)[i]}; "
                           f"it must be > 0")
    for key in ("damping", "c", "t_min"):
        bad = np.flatnonzero(getattr(rig, key) < 0)
        if bad.size:
            i = bad[0]
            raise RigError(f"{where}: {key} of wire {names[i]} is {getattr(rig, key)[i]}; "
                           f"it must be >= 0")
    bad = np.flatnonzero(~(rig.t_min < rig.t_max))
    if bad.size:
        i = bad[0]
        raise RigError(f"{where}: wire {names[i]} has t_min = {rig.t_min[i]} N >= t_max = "
                       f"{rig.t_max[i]} N; t_min must be below t_max")
    bad = np.flatnonzero(~(rig.tau_min < rig.tau_max))
    if bad.size:
        i = bad[0]
        raise RigError(f"{where}: drive of wire {names[i]} has torque_min = {rig.tau_min[i]} N m "
                       f">= torque_max = {rig.tau_max[i]} N m; the torque limits are inverted")
    for name, inertia in (("inertia about O'", rig.inertia_origin),
                          ("inertia about the centre of gravity", rig.inertia_com)):
        if not np.allclose(inertia, inertia.T, rtol=1e-9, atol=1e-12):
            raise RigError(f"{where}: body {name} is not symmetric: {inertia.tolist()}")
        eig = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
        if not eig.min() > 0:
            raise RigError(f"{where}: body {name} is not positive definite (eigenvalues "
                           f"{eig.tolist()} kg m^2); check body.inertia and body.inertia_about")
    eig_c = np.linalg.eigvalsh(rig.inertia_com)
    if eig_c.max() > eig_c.sum() - eig_c.max() + 1e-12 * eig_c.max():
        raise RigError(f"{where}: body inertia about the centre of gravity violates the triangle "
                       f"inequality (principal moments {eig_c.tolist()}): no rigid body has it")
    if not np.all(np.isfinite(rig.gravity)):
        raise RigError(f"{where}: gravity {rig.gravity} is not finite")
    # The structure matrix must have full rank at home, else the rig is not controllable there.
    from cdpr_drake.model.kinematics import wire_geometry  # late: kinematics imports this module

    R_home = rig.home_rotation()
    home_lengths = np.linalg.norm(
        rig.pulleys - rig.home_position - rig.attachments @ R_home.T, axis=1)
    if np.any(home_lengths <= 1e-9):
        i = int(np.argmin(home_lengths))
        raise RigError(f"{where}: wire {names[i]} has zero length at the home pose (its "
                       f"attachment coincides with its pulley); move the pulley or home pose")
    geo = wire_geometry(rig, rig.home_position, R_home)
    sv = np.linalg.svd(geo.J, compute_uv=False)
    if sv[-1] < 1e-9 * sv[0]:
        dup = [(names[i], names[j]) for i in range(m) for j in range(i + 1, m)
               if np.allclose(rig.pulleys[i], rig.pulleys[j])
               and np.allclose(rig.attachments[i], rig.attachments[j])]
        hint = f" (wires {dup} share both pulley and attachment)" if dup else ""
        rank = int(np.sum(sv > 1e-9 * sv[0]))
        raise RigError(f"{where}: the structure matrix J has rank {rank} < 6 at the home "
                       f"pose{hint}; "
                       f"move pulleys or attachments so the wires span all 6 directions")
    return rig
