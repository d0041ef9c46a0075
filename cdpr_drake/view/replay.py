"""The rig in 3-D with Drake's Meshcat: live during a run, and ``replay.html`` from saved logs.

:class:`RigScene` draws one rig on a :class:`pydrake.geometry.Meshcat` and moves it to a
sample of the logged signals. The scene tree, world frame W (z up, docs/model.md §1):

``/cdpr/tunnel``
    the test section, the box through the pulleys (line segments).
``/cdpr/pulleys/<wire>``
    the pulley point B_i of each wire, named by the rig's wire names.
``/cdpr/aircraft``
    the body frame B at the actual pose (``aircraft_state``: p_WO and the quaternion): the
    model from primitives at the rig's scale -- fuselage along body x with the nose at +x,
    wing along body y, tailplane and fin at the tail (-x), canopy on top (+z) -- sized from
    the attachment points P_i, which are drawn at ``attachments/<wire>``. Under
    ``limit_marks/<wire>`` a black sphere at P_i shows while that wire is outside its limits.
``/cdpr/desired``
    the same model, translucent, at the desired pose (``desired_motion``).
``/cdpr/wires/<wire>``
    the wire from B_i to A_i = p + R P_i: a unit cylinder along the frame's z axis, placed at
    B_i, turned onto u = (A_i - B_i)/l_i and scaled to the length l_i; its colour is its
    tension (:func:`wire_colors`).
``/cdpr/wind``
    an arrow along the free stream's flow direction, upstream of the model (winds that state
    one, as QuasiSteadyWind's ``flow_direction``).
``/cdpr/legend``
    a board with the colour scale and the marks (a matplotlib image on a quad).

A wire is drawn 6 mm in radius (the seed rig's is 0.5 mm) to be visible at the scene's scale.

:func:`write_replay` builds ``replay.html`` of a saved run from its logs alone (no
re-simulation, nothing added to the simulation's derivative path): a Meshcat animation
subsampled to :data:`REPLAY_FPS` frames per second and at most :data:`REPLAY_MAX_FRAMES`
frames, saved with ``Meshcat.StaticHtml`` so that it plays in any browser without a server.
Meshcat's viewer script (about 2.2 MB) is inside the file; a 4-s run adds about 0.5 MB of
animation (tests/test_visualization.py states the bound).

:class:`MeshcatRigVisualizer` is the live version, a LeafSystem that moves the scene every
``publish_period`` of simulated time; :func:`meshcat_callback` adds it to
:func:`cdpr_drake.sim.diagram.build_diagram` (``cdpr-drake simulate --meshcat``).
"""

import logging
import os
import tempfile
from typing import Optional

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.geometry import (
    Box, Cylinder, Ellipsoid, Mesh, Meshcat, MeshcatAnimation, MeshcatCone, Rgba, Sphere)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.framework import LeafSystem

from cdpr_drake.sim.run_folder import atomic_write
from cdpr_drake.view.plots import rig_of_results

__all__ = ["ROOT", "WIRE_STATUS", "WITHIN", "BELOW", "ABOVE", "SLACK", "SLACK_RGB", "ABOVE_RGB",
           "REPLAY_FPS", "REPLAY_MAX_FRAMES", "wire_status", "wire_colors", "frame_samples",
           "RigScene", "record_replay", "write_replay", "MeshcatRigVisualizer",
           "meshcat_callback"]

ROOT = "/cdpr"

#: Wire status codes of :func:`wire_status`.
WITHIN, BELOW, ABOVE, SLACK = 0, 1, 2, 3
WIRE_STATUS = {WITHIN: "within [t_min, t_max]", BELOW: "taut, below t_min",
               ABOVE: "above t_max", SLACK: "slack (no tension)"}
SLACK_RGB = (0.62, 0.62, 0.62)
ABOVE_RGB = (1.0, 0.0, 1.0)
#: The part of matplotlib's "turbo" map that spans t_min .. t_max (its ends are near black
#: and dark red, too close to the marks and the slack grey).
_COLORMAP_RANGE = (0.08, 0.92)

REPLAY_FPS = 30.0
REPLAY_MAX_FRAMES = 600

WIRE_RADIUS = 0.006  # m, drawn (not the rig's wire)
_BODY_RGBA = Rgba(0.86, 0.86, 0.88, 1.0)
_CANOPY_RGBA = Rgba(0.35, 0.37, 0.42, 1.0)
_GHOST_RGBA = Rgba(0.3, 0.8, 0.5, 0.28)
_ATTACHMENT_RGBA = Rgba(0.15, 0.15, 0.15, 1.0)
_MARK_RGBA = Rgba(0.0, 0.0, 0.0, 1.0)
_PULLEY_RGBA = Rgba(0.25, 0.25, 0.28, 1.0)
_TUNNEL_RGBA = Rgba(0.35, 0.35, 0.4, 1.0)
_WIND_RGBA = Rgba(0.2, 0.25, 0.45, 1.0)


# ---------------------------------------------------------------------------
# Tension colours
# ---------------------------------------------------------------------------

def wire_status(tensions, slack, t_min, t_max) -> np.ndarray:
    """Status code of each wire (same shape as ``tensions`` [N]): :data:`SLACK` where the
    ``slack`` flag (ElasticWires' output, 1.0 where l <= l0) is set or the tension is not
    positive, else :data:`ABOVE` above t_max, :data:`BELOW` below t_min, :data:`WITHIN`.
    ``t_min``/``t_max``: per wire (m,) or scalars [N]."""
    t = np.asarray(tensions, float)
    s = np.broadcast_to(np.asarray(slack, float), t.shape)
    status = np.full(t.shape, WITHIN, dtype=int)
    status[t < t_min] = BELOW
    status[t > t_max] = ABOVE
    status[(s > 0.5) | (t <= 0.0)] = SLACK
    return status


def wire_colors(tensions, slack, t_min, t_max) -> np.ndarray:
    """RGB in [0, 1] of each wire (shape of ``tensions`` + (3,)): matplotlib's "turbo" map
    from blue at t_min to red at t_max (clamped there for a taut wire below t_min);
    :data:`ABOVE_RGB` (magenta) above t_max; :data:`SLACK_RGB` (grey) when slack."""
    from matplotlib import colormaps

    t = np.asarray(tensions, float)
    lo, hi = np.asarray(t_min, float), np.asarray(t_max, float)
    fraction = np.clip((t - lo) / np.maximum(hi - lo, 1e-12), 0.0, 1.0)
    a, b = _COLORMAP_RANGE
    rgb = colormaps["turbo"](a + (b - a) * fraction)[..., :3]
    status = wire_status(t, slack, t_min, t_max)
    rgb[status == ABOVE] = ABOVE_RGB
    rgb[status == SLACK] = SLACK_RGB
    return rgb


# ---------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------

def _pose(position, quaternion_wxyz) -> RigidTransform:
    q = np.asarray(quaternion_wxyz, float)
    return RigidTransform(Quaternion(q / np.linalg.norm(q)), np.asarray(position, float))


def _aircraft_parts(attachments):
    """(name, shape, X_B_part) of the model from primitives, sized from the attachment points
    P_i [m] (body frame): fuselage along x, nose at +x, wing along y, tail at -x."""
    P = np.asarray(attachments, float)
    x_back, x_front = float(P[:, 0].min()), float(P[:, 0].max())
    length = x_front - x_back if x_front - x_back > 0.1 else 0.5
    x_back, x_front = x_back - 0.03 * length, x_front + 0.06 * length
    xc, half = 0.5 * (x_back + x_front), 0.5 * (x_front - x_back)
    r = 0.055 * length
    y_tip = float(np.abs(P[:, 1]).max())
    span = max(2.0 * y_tip, 0.5 * length)
    x_wing = float(P[np.argmax(np.abs(P[:, 1])), 0]) if y_tip > 0.05 * length else xc + 0.1 * length
    thin = 0.012 * length
    x_tail = x_back + 0.08 * length
    return [
        ("fuselage", Ellipsoid(half, r, r), RigidTransform([xc, 0.0, 0.0])),
        ("canopy", Ellipsoid(0.1 * length, 0.55 * r, 0.5 * r),
         RigidTransform([x_front - 0.24 * length, 0.0, 0.75 * r])),
        ("wing", Box(0.16 * length, span, thin), RigidTransform([x_wing, 0.0, 0.0])),
        ("tailplane", Box(0.09 * length, 0.38 * span, thin), RigidTransform([x_tail, 0.0, 0.0])),
        ("fin", Box(0.1 * length, thin, 0.16 * length),
         RigidTransform([x_tail, 0.0, r + 0.06 * length])),
    ]


def _box_edges(lo, hi):
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    edges = [(i, j) for i in range(8) for j in range(i + 1, 8)
             if np.count_nonzero(corners[i] != corners[j]) == 1]
    return corners[[i for i, _ in edges]].T.copy(), corners[[j for _, j in edges]].T.copy()


def _flow_direction(wind) -> Optional[np.ndarray]:
    direction = getattr(wind, "flow_direction", None)
    if direction is None:
        return None
    d = np.asarray(direction, float)
    n = np.linalg.norm(d)
    return d / n if n > 0 else None


def _legend_image(path, rig, wind):
    """The legend board's picture (PNG): the colour scale t_min .. t_max and the marks."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    lo, hi = float(np.min(rig.t_min)), float(np.max(rig.t_max))
    per_wire = not (np.all(rig.t_min == lo) and np.all(rig.t_max == hi))
    fig = Figure(figsize=(2.4, 3.6), dpi=100, facecolor="white")
    FigureCanvasAgg(fig)
    bar = fig.add_axes([0.08, 0.42, 0.16, 0.48])
    a, b = _COLORMAP_RANGE
    from matplotlib import colormaps
    bar.imshow(np.linspace(b, a, 128)[:, None], aspect="auto", cmap=colormaps["turbo"],
               vmin=0.0, vmax=1.0, extent=(0, 1, lo, hi))
    bar.set_xticks([])
    bar.yaxis.tick_right()
    bar.set_yticks([lo, 0.5 * (lo + hi), hi])
    bar.set_yticklabels([f"{lo:g} N" + (" (t_min)" if not per_wire else " (t_min_i)"),
                         f"{0.5 * (lo + hi):g} N",
                         f"{hi:g} N" + (" (t_max)" if not per_wire else " (t_max_i)")],
                        fontsize=8)
    fig.text(0.5, 0.95, "wire tension", ha="center", va="center", fontsize=10, weight="bold")
    rows = [(ABOVE_RGB, "above t_max"), (SLACK_RGB, "slack"),
            ((0.0, 0.0, 0.0), "● at the attachment:\noutside its limits"),
            ((0.3, 0.8, 0.5), "translucent: desired pose")]
    direction = _flow_direction(wind)
    if direction is not None:
        speed = getattr(wind, "airspeed", None)
        text = "arrow: wind" + ("" if speed is None else f" {speed:g} m/s")
        rows.append((_WIND_RGBA.rgba[:3], text))
    for k, (color, text) in enumerate(rows):
        y = 0.33 - 0.075 * k
        fig.patches.append(Rectangle((0.08, y - 0.018), 0.1, 0.036, transform=fig.transFigure,
                                     facecolor=color, edgecolor="0.3", lw=0.5))
        fig.text(0.22, y, text, va="center", fontsize=8, linespacing=0.9)
    fig.savefig(path, dpi=200, facecolor="white")


def _legend_mesh(folder, rig, wind, width, height):
    """An OBJ quad (normal +x, width along +y, height along +z, centred) textured with the
    legend picture; returns the OBJ path."""
    _legend_image(os.path.join(folder, "legend.png"), rig, wind)
    with open(os.path.join(folder, "legend.mtl"), "w") as f:
        f.write("newmtl legend\nKa 1 1 1\nKd 1 1 1\nmap_Kd legend.png\n")
    w, h = 0.5 * width, 0.5 * height
    with open(os.path.join(folder, "legend.obj"), "w") as f:
        f.write("mtllib legend.mtl\nusemtl legend\n"
                f"v 0 {-w} {-h}\nv 0 {w} {-h}\nv 0 {w} {h}\nv 0 {-w} {h}\n"
                "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 1 0 0\n"
                "f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")
    return os.path.join(folder, "legend.obj")


# ---------------------------------------------------------------------------
# The scene
# ---------------------------------------------------------------------------

class RigScene:
    """One rig drawn on ``meshcat`` under :data:`ROOT` (see the module docstring for the
    scene tree). ``wind``: the scenario's wind config (for the arrow; None draws none).
    ``show_desired``: draw the translucent desired-pose model."""

    def __init__(self, meshcat: Meshcat, rig, wind=None, show_desired: bool = True):
        self.meshcat = meshcat
        self.rig = rig
        self.names = list(rig.wire_names)
        self.show_desired = show_desired
        self._pulleys = np.asarray(rig.pulleys, float)
        self._attachments = np.asarray(rig.attachments, float)
        home = np.asarray(rig.home_position, float)
        points = np.vstack([self._pulleys, home + self._attachments])
        margin = 0.15 * max(np.ptp(self._attachments[:, 0]), 0.3)
        lo = np.minimum(self._pulleys.min(0), points.min(0) - margin)
        hi = np.maximum(self._pulleys.max(0), points.max(0) + margin)
        self.bounds = (lo, hi)
        meshcat.Delete(ROOT)
        meshcat.SetProperty("/Axes", "visible", False)
        meshcat.SetProperty("/Grid", "visible", False)  # the tunnel box is the reference
        self._draw_tunnel(lo, hi)
        self._draw_aircraft(f"{ROOT}/aircraft", _BODY_RGBA, marks=True)
        if show_desired:
            self._draw_aircraft(f"{ROOT}/desired", _GHOST_RGBA, marks=False)
        for name in self.names:
            path = f"{ROOT}/wires/{name}/wire"
            meshcat.SetObject(path, Cylinder(WIRE_RADIUS, 1.0), Rgba(0.5, 0.5, 0.5, 1.0))
            meshcat.SetTransform(path, RigidTransform([0.0, 0.0, 0.5]))
        self._camera_and_legend(lo, hi, wind)
        self._draw_wind(lo, hi, wind)

    # -- static parts ------------------------------------------------------------
    def _draw_tunnel(self, lo, hi):
        start, end = _box_edges(lo, hi)
        self.meshcat.SetLineSegments(f"{ROOT}/tunnel", start, end, 2.0, _TUNNEL_RGBA)
        size = 0.02 * float(np.max(hi - lo))
        for name, B in zip(self.names, self._pulleys):
            path = f"{ROOT}/pulleys/{name}"
            self.meshcat.SetObject(path, Sphere(size), _PULLEY_RGBA)
            self.meshcat.SetTransform(path, RigidTransform(B))

    def _draw_aircraft(self, root, rgba, marks):
        for name, shape, X in _aircraft_parts(self._attachments):
            color = rgba if name != "canopy" or rgba.a() < 1 else _CANOPY_RGBA
            self.meshcat.SetObject(f"{root}/{name}", shape, color)
            self.meshcat.SetTransform(f"{root}/{name}", X)
        if not marks:
            return
        size = 0.012 * max(np.ptp(self._attachments[:, 0]), 0.3)
        for name, P in zip(self.names, self._attachments):
            self.meshcat.SetObject(f"{root}/attachments/{name}", Sphere(size), _ATTACHMENT_RGBA)
            self.meshcat.SetTransform(f"{root}/attachments/{name}", RigidTransform(P))
            self.meshcat.SetObject(f"{root}/limit_marks/{name}", Sphere(2.2 * size), _MARK_RGBA)
            self.meshcat.SetTransform(f"{root}/limit_marks/{name}", RigidTransform(P))
            self.meshcat.SetProperty(f"{root}/limit_marks/{name}", "visible", False)

    def _camera_and_legend(self, lo, hi, wind):
        center = 0.5 * (lo + hi)
        size = float(np.linalg.norm(hi - lo))
        view = np.array([0.55, -0.78, 0.3])
        view /= np.linalg.norm(view)
        self.meshcat.SetCameraPose(center + 0.75 * size * view, center)
        # The board stands left of the tunnel as the camera sees it (the wind arrow comes
        # from the right), facing the camera.
        toward = np.array([view[0], view[1], 0.0]) / np.linalg.norm(view[:2])
        right = np.cross(-toward, [0.0, 0.0, 1.0])
        height = 0.75 * float(hi[2] - lo[2]) if hi[2] > lo[2] else 0.5
        width = height * 2.4 / 3.6
        half_width = 0.5 * float(np.abs(right[:2]) @ (hi - lo)[:2])
        place = center - (half_width + 0.55 * width) * right - 0.5 * half_width * toward
        R = RotationMatrix(np.column_stack([toward, right, [0.0, 0.0, 1.0]]))
        with tempfile.TemporaryDirectory(prefix="cdpr-legend-") as folder:
            mesh = _legend_mesh(folder, self.rig, wind, width, height)
            self.meshcat.SetObject(f"{ROOT}/legend", Mesh(mesh), Rgba(1, 1, 1, 1))
        self.meshcat.SetTransform(f"{ROOT}/legend", RigidTransform(R, place))

    def _draw_wind(self, lo, hi, wind):
        direction = _flow_direction(wind)
        if direction is None:
            return
        center = 0.5 * (lo + hi)
        extent = 0.5 * float(np.abs(direction) @ (hi - lo))
        length = 0.35 * float(np.max(hi - lo))
        start = center - direction * (extent + 0.15 * length + length)
        root = f"{ROOT}/wind"
        shaft, head = 0.78 * length, 0.22 * length
        self.meshcat.SetObject(f"{root}/shaft", Cylinder(0.012 * length, shaft), _WIND_RGBA)
        self.meshcat.SetTransform(f"{root}/shaft", RigidTransform([0.0, 0.0, 0.5 * shaft]))
        # MeshcatCone has its apex at its frame's origin and opens along +z: turned over,
        # with the apex at the arrow's tip.
        self.meshcat.SetObject(f"{root}/head", MeshcatCone(head, 0.05 * length, 0.05 * length),
                               _WIND_RGBA)
        self.meshcat.SetTransform(f"{root}/head", RigidTransform(
            RollPitchYaw(np.pi, 0.0, 0.0), [0.0, 0.0, length]))
        self.meshcat.SetTransform(root, RigidTransform(
            RotationMatrix.MakeFromOneVector(direction, 2), start))

    # -- one sample ----------------------------------------------------------------
    def set_sample(self, aircraft_state, wire_tension, wire_slack, desired_motion=None,
                   time: Optional[float] = None) -> None:
        """Move the scene to one sample: ``aircraft_state`` (13) [p_WO, quaternion wxyz, ...],
        ``wire_tension`` (m) [N], ``wire_slack`` (m) flags, ``desired_motion`` (19, or None).
        ``time``: None shows it now; a time [s] records it into the animation at that time
        (``Meshcat.StartRecording`` first)."""
        mc = self.meshcat
        X_WB = _pose(aircraft_state[:3], aircraft_state[3:7])
        mc.SetTransform(f"{ROOT}/aircraft", X_WB, time)
        if self.show_desired and desired_motion is not None:
            mc.SetTransform(f"{ROOT}/desired", _pose(desired_motion[:3], desired_motion[3:7]),
                            time)
        A = (X_WB.rotation().matrix() @ self._attachments.T).T + X_WB.translation()
        status = wire_status(wire_tension, wire_slack, self.rig.t_min, self.rig.t_max)
        rgb = wire_colors(wire_tension, wire_slack, self.rig.t_min, self.rig.t_max)
        for i, name in enumerate(self.names):
            L = A[i] - self._pulleys[i]
            length = float(np.linalg.norm(L))
            path = f"{ROOT}/wires/{name}"
            R = RotationMatrix.MakeFromOneVector(L / length, 2) if length > 0 else RotationMatrix()
            mc.SetTransform(path, RigidTransform(R, self._pulleys[i]), time)
            mc.SetProperty(path, "scale", [1.0, 1.0, max(length, 1e-6)], time)
            color = [float(c) for c in rgb[i]]
            if time is None:
                mc.SetProperty(f"{path}/wire", "color", color + [1.0])
            else:  # an animation track binds to the mesh itself: its material's colour
                mc.SetProperty(f"{path}/wire/<object>", "material.color", color, time)
            mc.SetProperty(f"{ROOT}/aircraft/limit_marks/{name}", "visible",
                           bool(status[i] != WITHIN), time)


# ---------------------------------------------------------------------------
# Replay from the logs
# ---------------------------------------------------------------------------

def frame_samples(time, fps: float = REPLAY_FPS, max_frames: int = REPLAY_MAX_FRAMES):
    """``(indices, fps)``: the logged sample nearest to each animation frame k / fps after the
    first sample (k = 0, 1, ... to the last sample), at ``fps`` or, when that would make more
    than ``max_frames`` frames, at the lower rate that makes ``max_frames``."""
    t = np.asarray(time, float)
    if t.ndim != 1 or len(t) == 0:
        raise ValueError(f"time has shape {t.shape}; give the (n,) logged sample times")
    if not (fps > 0 and max_frames >= 1):
        raise ValueError(f"fps is {fps} and max_frames {max_frames}; give fps > 0 and "
                         f"max_frames >= 1")
    duration = float(t[-1] - t[0])
    if duration * fps + 1 > max_frames:
        fps = (max_frames - 1) / duration if max_frames > 1 else 1.0 / max(duration, 1e-9)
    frames = t[0] + np.arange(int(np.floor(duration * fps + 1e-9)) + 1) / fps
    after = np.clip(np.searchsorted(t, frames), 0, len(t) - 1)   # first sample at or after
    before = np.clip(after - 1, 0, len(t) - 1)
    nearest = np.where(np.abs(t[before] - frames) <= np.abs(t[after] - frames), before, after)
    return nearest, float(fps)


_REQUIRED = ("aircraft_state", "wire_tension")


def record_replay(scene: RigScene, results, fps: float = REPLAY_FPS,
                  max_frames: int = REPLAY_MAX_FRAMES) -> int:
    """Record ``results``' logs into ``scene``'s Meshcat as an animation (looping, playing on
    load) and publish it; the scene shows the first sample. Returns the number of frames."""
    missing = [name for name in _REQUIRED if name not in results.signals]
    if missing:
        raise ValueError(f"the run has no {missing} logged; a replay needs aircraft_state and "
                         f"wire_tension (logged: {sorted(results.signals)})")
    idx, fps = frame_samples(results.time, fps, max_frames)
    state, tension = results["aircraft_state"], results["wire_tension"]
    slack = (results["wire_slack"] if "wire_slack" in results.signals
             else np.zeros_like(tension))
    desired = results["desired_motion"] if "desired_motion" in results.signals else None
    if desired is None and scene.show_desired:
        scene.meshcat.SetProperty(f"{ROOT}/desired", "visible", False)
    mc = scene.meshcat
    first = idx[0]
    scene.set_sample(state[first], tension[first], slack[first],
                     None if desired is None else desired[first])
    mc.StartRecording(fps, set_visualizations_while_recording=False)
    for k, i in enumerate(idx):
        scene.set_sample(state[i], tension[i], slack[i], None if desired is None else desired[i],
                         time=k / fps)
    mc.StopRecording()
    animation = mc.get_mutable_recording()
    animation.set_loop_mode(MeshcatAnimation.LoopMode.kLoopRepeat)
    animation.set_repetitions(1_000_000)
    mc.PublishRecording()
    return len(idx)


def _scenario_wind(results):
    try:
        return results.scenario.wind
    except Exception:  # noqa: BLE001 -- a plugin that is gone: draw no wind arrow
        return None


def write_replay(results, folder, rig=None, *, fps: float = REPLAY_FPS,
                 max_frames: int = REPLAY_MAX_FRAMES, filename: str = "replay.html") -> str:
    """Write ``folder/replay.html``: the run's 3-D replay from its logs (see the module
    docstring), playable in a browser from disk. ``rig``: the run's rig (default: its
    scenario's, :func:`cdpr_drake.view.plots.rig_of_results`). Returns the path."""
    rig = rig_of_results(results) if rig is None else rig
    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(max(level, logging.WARNING))  # not "Meshcat listening on port ...":
    try:                                              # this server is never connected to
        meshcat = Meshcat()
    finally:
        drake_log.setLevel(level)
    try:
        scene = RigScene(meshcat, rig, _scenario_wind(results))
        record_replay(scene, results, fps, max_frames)
        html = meshcat.StaticHtml()
    finally:
        del meshcat
    name = _scenario_name(results)
    html = html.replace("<title>Drake MeshCat</title>",
                        f"<title>cdpr_drake replay: {name}</title>", 1)
    os.makedirs(folder, exist_ok=True)
    return atomic_write(os.path.join(folder, filename), lambda f: f.write(html))


def _scenario_name(results) -> str:
    import html
    import re

    match = re.search(r"^name:[ \t]*(.*?)[ \t]*$", results.scenario_yaml, flags=re.M)
    return html.escape(match.group(1).strip("'\"") if match else "run")


# ---------------------------------------------------------------------------
# Live
# ---------------------------------------------------------------------------

class MeshcatRigVisualizer(LeafSystem):
    """Moves a :class:`RigScene` to the diagram's signals while it runs.

    .. pydrake_system::

        name: MeshcatRigVisualizer
        input_ports:
        - aircraft_state
        - wire_tension
        - wire_slack
        - desired_motion (when with_desired)

    Publishes every ``publish_period`` [s] of simulated time, at initialization, and on a
    forced publish. Float only, like Drake's MeshcatVisualizer; it has no state and no
    output, so it adds publish events and nothing to the derivative path.
    """

    def __init__(self, scene: RigScene, publish_period: float = 1.0 / 32, with_desired=True):
        super().__init__()
        if not publish_period > 0:
            raise ValueError(f"publish_period is {publish_period}; give a positive period [s]")
        m = len(scene.names)
        self._scene = scene
        self._state = self.DeclareVectorInputPort("aircraft_state", 13)
        self._tension = self.DeclareVectorInputPort("wire_tension", m)
        self._slack = self.DeclareVectorInputPort("wire_slack", m)
        self._desired = (self.DeclareVectorInputPort("desired_motion", 19) if with_desired
                         else None)
        self.DeclarePeriodicPublishEvent(publish_period, 0.0, self._publish)
        self.DeclareForcedPublishEvent(self._publish)
        self.DeclareInitializationPublishEvent(self._publish)

    def _publish(self, context):
        desired = None if self._desired is None else self._desired.Eval(context)
        self._scene.set_sample(self._state.Eval(context), self._tension.Eval(context),
                               self._slack.Eval(context), desired)
        self._scene.meshcat.SetSimulationTime(context.get_time())


def meshcat_callback(meshcat: Meshcat, wind=None, publish_period: float = 1.0 / 32):
    """A :func:`~cdpr_drake.sim.diagram.build_diagram` callback that draws the rig on ``meshcat``
    and adds a :class:`MeshcatRigVisualizer` ("meshcat_visualizer") fed by the rig part's
    ``aircraft_state``, ``wire_tension``, ``wire_slack`` and the control part's
    ``desired_motion`` (when it has one). ``wind``: the scenario's wind config (arrow)."""

    def add(builder, parts):
        with_desired = parts.control.HasOutputPort("desired_motion")
        scene = RigScene(meshcat, parts.rig_model, wind, show_desired=with_desired)
        vis = builder.AddNamedSystem("meshcat_visualizer",
                                     MeshcatRigVisualizer(scene, publish_period, with_desired))
        for port in ("aircraft_state", "wire_tension", "wire_slack"):
            builder.Connect(parts.rig.GetOutputPort(port), vis.GetInputPort(port))
        if with_desired:
            builder.Connect(parts.control.GetOutputPort("desired_motion"),
                            vis.GetInputPort("desired_motion"))

    return add
