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
import yaml
from pydrake.common.yaml import yaml_load_file, yaml_load_typed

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
        it has left the rig (a run stops there, see :func:`cdpr_drake.simulate.run_diagram`)."""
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
    try:
        raw = yaml_load_file(path)
    except yaml.YAMLError as e:
        raise RigError(f"rig file {path!r} is not valid YAML: {e}") from None
    _check_schema(raw, RigFile, "", f"rig file {path!r}")
    try:
        data = yaml_load_typed(schema=RigFile, filename=path)
    except (RuntimeError, AssertionError, KeyError, TypeError, ValueError) as e:
        raise RigError(f"rig file {path!r}: {e}") from None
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


def rig_from_file_data(data: RigFile, source: str = "<rig>") -> Rig:
    """Convert the schema dataclasses to a validated SI :class:`Rig`."""
    where = f"rig {source!r}"
    if data.length_unit not in _LENGTH_SCALE:
        raise RigError(f"{where}: length_unit is {data.length_unit!r}; use 'm' or 'mm'")
    s = _LENGTH_SCALE[data.length_unit]
    m = len(data.wires)
    if m < 7:
        raise RigError(f"{where}: wires lists {m} wires; a redundantly actuated 6-DOF rig "
                       f"needs at least 7")

    def vec3(value, name):
        arr = np.asarray(value, dtype=float)
        if arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise RigError(f"{where}: {name} is {value!r}; give 3 finite numbers [x, y, z]")
        return arr

    optional = {"damping": 0.0, "winch_inertia": 0.0, "winch_viscosity": 0.0}

    def prop(wire_i, group, key):
        own = getattr(getattr(data.wires[wire_i], group), key)
        default = getattr(data.wire_defaults if group == "wire" else data.drive_defaults, key)
        value = own if own is not None else default if default is not None else optional.get(key)
        if value is None:
            raise RigError(f"{where}: wires[{wire_i}].{group}.{key} is not set and "
                           f"{group}_defaults.{key} is missing; set one of them")
        return float(value)

    names = [w.name or f"wire{i + 1}" for i, w in enumerate(data.wires)]
    if len(set(names)) != m:
        raise RigError(f"{where}: wire names {names} are not unique; give each wire its own name")
    pulleys = np.array([vec3(w.pulley, f"wires[{i}].pulley") for i, w in enumerate(data.wires)]) * s
    attach = np.array([vec3(w.attachment, f"wires[{i}].attachment")
                       for i, w in enumerate(data.wires)]) * s
    per = {key: np.array([prop(i, "wire", key) for i in range(m)])
           for key in ("ea", "t_min", "t_max", "damping")}
    drive = {key: np.array([prop(i, "drive", key) for i in range(m)])
             for key in ("motor_inertia", "winch_inertia", "motor_viscosity", "winch_viscosity",
                         "winch_radius", "reducer_ratio", "torque_min", "torque_max")}
    for key in ("reducer_ratio", "winch_radius"):
        bad = np.flatnonzero(~(drive[key] > 0))
        if bad.size:
            raise RigError(f"{where}: drive {key} of wire {names[bad[0]]} is "
                           f"{drive[key][bad[0]]}; it must be > 0")
    n = drive["reducer_ratio"]
    a = drive["motor_inertia"] + drive["winch_inertia"] / n**2
    c = drive["motor_viscosity"] + drive["winch_viscosity"] / n**2
    r = drive["winch_radius"] * s / n

    body = data.body
    com = vec3(body.com, "body.com") * s
    inertia = np.asarray(body.inertia, dtype=float)
    if inertia.shape != (3, 3):
        raise RigError(f"{where}: body.inertia has shape {inertia.shape}; give a 3x3 list of rows")
    if body.mass is None:
        raise RigError(f"{where}: body.mass is not set; give the body's mass in kg")
    mass = float(body.mass)
    if not mass > 0:
        raise RigError(f"{where}: body.mass is {body.mass}; it must be > 0 kg")
    if body.inertia_about == "origin":
        inertia_o = inertia
        inertia_c = _shift_inertia(inertia, mass, com, to_com=True)
    elif body.inertia_about == "com":
        inertia_c = inertia
        inertia_o = _shift_inertia(inertia, mass, com, to_com=False)
    else:
        raise RigError(f"{where}: body.inertia_about is {body.inertia_about!r}; use 'origin' "
                       f"(about O') or 'com' (about the centre of gravity)")

    rig = Rig(
        name=data.name,
        pulleys=pulleys, attachments=attach,
        ea=per["ea"], t_min=per["t_min"], t_max=per["t_max"], damping=per["damping"],
        a=a, c=c, r=r, tau_min=drive["torque_min"], tau_max=drive["torque_max"],
        mass=mass, com=com, inertia_origin=inertia_o, inertia_com=inertia_c,
        gravity=vec3(data.gravity, "gravity"),
        home_position=vec3(data.home.position, "home.position") * s,
        home_rpy=vec3(data.home.rpy, "home.rpy"),
        wire_names=tuple(names),
    )
    rig = Rig(**{f.name: _frozen(getattr(rig, f.name)) for f in dataclasses.fields(rig)})
    return _validated(rig, where)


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
    from cdpr_drake.kinematics import wire_geometry  # late: kinematics imports this module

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
