"""The 3-D scene: tension colours, the wire geometry against the logged pose, the scene paths,
replay.html's size and contents, and the live visualiser in a diagram (no browser here; the
browser test is tests/test_browser.py)."""

import base64
import os
import re

import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.math import RollPitchYaw

import cdpr_drake as cd
from cdpr_drake.view import replay as vis
from cdpr_drake.model.rig import load_rig
from replay_runs import moving_run


@pytest.fixture(scope="module")
def rig():
    return load_rig()


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat()


class RecordingMeshcat:
    """Stands in for Meshcat: keeps the last transform and property set on each path."""

    def __init__(self):
        self.objects, self.transforms, self.properties = {}, {}, {}

    def SetObject(self, path, shape, rgba=None):
        self.objects[path] = (shape, rgba)

    def SetLineSegments(self, path, start, end, width, rgba):
        self.objects[path] = (start, end)

    def SetTransform(self, path, X, time=None):
        self.transforms[path] = X

    def SetProperty(self, path, name, value, time=None):
        self.properties[path, name] = value

    def SetCameraPose(self, camera, target):
        self.camera = (np.asarray(camera), np.asarray(target))

    def Delete(self, path):
        pass


# ---- colours -------------------------------------------------------------------------

def test_wire_status_and_colours_by_tension():
    t_min, t_max = np.array([10.0, 10.0, 10.0, 10.0, 10.0]), np.array([1200.0] * 5)
    tensions = np.array([10.0, 1200.0, 1300.0, 4.0, 500.0])
    slack = np.array([0, 0, 0, 0, 1.0])
    status = vis.wire_status(tensions, slack, t_min, t_max)
    assert status.tolist() == [vis.WITHIN, vis.WITHIN, vis.ABOVE, vis.BELOW, vis.SLACK]
    rgb = vis.wire_colors(tensions, slack, t_min, t_max)
    blue, red = rgb[0], rgb[1]
    assert blue[2] > 0.6 and blue[0] < 0.35  # t_min: blue
    assert red[0] > 0.6 and red[2] < 0.2     # t_max: red
    np.testing.assert_allclose(rgb[2], vis.ABOVE_RGB)
    np.testing.assert_allclose(rgb[3], rgb[0])  # taut below t_min: the low end
    np.testing.assert_allclose(rgb[4], vis.SLACK_RGB)
    # A zero tension is slack whatever the flag; per-wire limits apply per wire.
    assert vis.wire_status([0.0], [0.0], 10.0, 1200.0).tolist() == [vis.SLACK]
    assert vis.wire_status([50.0, 50.0], [0, 0], [10.0, 60.0], [1200.0, 1200.0]).tolist() == [
        vis.WITHIN, vis.BELOW]


def test_frames_are_the_samples_nearest_to_k_over_fps():
    t = np.arange(2001) * 0.002  # 4 s logged every 2 ms
    idx, fps = vis.frame_samples(t, fps=30.0, max_frames=600)
    assert fps == 30.0 and len(idx) == 121
    assert np.max(np.abs(t[idx] - np.arange(121) / 30.0)) <= 0.001 + 1e-12
    long = np.arange(30001) * 0.002  # 60 s: capped at 600 frames, the rate lowered
    idx, fps = vis.frame_samples(long, fps=30.0, max_frames=600)
    assert len(idx) == 600 and fps == pytest.approx(599 / 60.0)
    assert idx[0] == 0 and idx[-1] == len(long) - 1
    with pytest.raises(ValueError, match="fps"):
        vis.frame_samples(t, fps=0.0)


# ---- geometry ---------------------------------------------------------------------------

def test_each_wire_runs_from_its_pulley_to_its_attachment_at_the_logged_pose(rig):
    fake = RecordingMeshcat()
    scene = vis.RigScene(fake, rig, cd.load_scenario().wind)
    p = rig.home_position + np.array([0.01, -0.02, 0.03])
    R = RollPitchYaw(0.05, -0.1, 0.2).ToRotationMatrix()
    q = R.ToQuaternion()
    state = np.concatenate([p, [q.w(), q.x(), q.y(), q.z()], np.zeros(6)])
    tensions = np.array([10.0, 1200.0, 1300.0, 4.0, 500.0, 600.0, 700.0, 800.0])
    slack = np.array([0, 0, 0, 0, 1.0, 0, 0, 0])
    scene.set_sample(state, tensions, slack)
    X = fake.transforms["/cdpr/aircraft"]
    np.testing.assert_allclose(X.translation(), p, atol=1e-12)
    np.testing.assert_allclose(X.rotation().matrix(), R.matrix(), atol=1e-12)
    for i, name in enumerate(rig.wire_names):
        A = p + R.matrix() @ rig.attachments[i]  # docs/model.md §3: A_i = p + R P_i
        X_wire = fake.transforms[f"/cdpr/wires/{name}"]
        length = fake.properties[f"/cdpr/wires/{name}", "scale"][2]
        np.testing.assert_allclose(X_wire.translation(), rig.pulleys[i], atol=1e-12)
        np.testing.assert_allclose(X_wire.translation() + X_wire.rotation().matrix()
                                   @ [0.0, 0.0, length], A, atol=1e-12)
        outside = fake.properties[f"/cdpr/aircraft/limit_marks/{name}", "visible"]
        assert outside == (i in (2, 3, 4)), name  # above t_max, below t_min, slack
    grey = fake.properties["/cdpr/wires/w5/wire", "color"]
    np.testing.assert_allclose(grey, list(vis.SLACK_RGB) + [1.0])
    # The camera looks at the middle of the tunnel box, which holds every pulley.
    lo, hi = scene.bounds
    assert np.all(rig.pulleys >= lo - 1e-12) and np.all(rig.pulleys <= hi + 1e-12)
    np.testing.assert_allclose(fake.camera[1], 0.5 * (lo + hi))


def test_the_aircraft_is_built_along_its_body_axes(rig):
    parts = {name: (shape, X) for name, shape, X in vis._aircraft_parts(rig.attachments)}
    fuselage, X_f = parts["fuselage"]
    assert fuselage.a() > 4 * fuselage.b()               # long along body x
    nose = X_f.translation()[0] + fuselage.a()
    assert nose > rig.attachments[:, 0].max()            # nose ahead (+x) of w2's attachment
    wing, X_w = parts["wing"]
    assert wing.depth() == pytest.approx(2 * np.abs(rig.attachments[:, 1]).max())  # tip to tip
    assert parts["fin"][1].translation()[0] < 0 < parts["fin"][1].translation()[2]  # tail, top
    assert parts["tailplane"][1].translation()[0] < X_w.translation()[0]


def test_scene_paths_name_every_wire(rig, meshcat):
    vis.RigScene(meshcat, rig, cd.load_scenario().wind)
    for name in rig.wire_names:
        for path in (f"/cdpr/wires/{name}", f"/cdpr/pulleys/{name}",
                     f"/cdpr/aircraft/attachments/{name}", f"/cdpr/aircraft/limit_marks/{name}"):
            assert meshcat.HasPath(path), path
    for path in ("/cdpr/tunnel", "/cdpr/aircraft/fuselage", "/cdpr/desired/wing",
                 "/cdpr/wind/head", "/cdpr/legend"):
        assert meshcat.HasPath(path), path


# ---- replay.html -------------------------------------------------------------------------

def _payloads(html):
    return [base64.b64decode(b) for b in
            re.findall(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]+)', html)]


def test_replay_html_names_every_wire_and_has_a_bounded_size(tmp_path, rig):
    path = vis.write_replay(moving_run(rig, duration=4.0), tmp_path, rig)
    assert path == os.path.join(tmp_path, "replay.html")
    with open(path) as f:
        text = f.read()
    assert "<title>cdpr_drake replay: paper_section6_stiffness</title>" in text
    payloads = _payloads(text)
    blob = b"".join(payloads)
    for name in rig.wire_names:
        assert f"/cdpr/wires/{name}".encode() in blob
    animation = [p for p in payloads if b"set_animation" in p]
    assert len(animation) == 1 and b"material.color" in animation[0]
    # The size this repository promises (README): Meshcat's viewer script is ~2.2 MB of it;
    # 121 frames of a 4-s run add ~0.4 MB.
    size = os.path.getsize(path)
    assert 2.0e6 < size < 3.0e6, size
    assert len(animation[0]) < 0.5e6


def test_a_long_run_is_subsampled_to_a_bounded_replay(tmp_path, rig):
    path = vis.write_replay(moving_run(rig, duration=60.0, dt=0.01), tmp_path, rig)
    assert os.path.getsize(path) < 4.0e6


def test_a_replay_needs_the_pose_and_the_tensions(tmp_path, rig):
    run = moving_run(rig, duration=0.1)
    del run.signals["wire_tension"]
    with pytest.raises(ValueError, match="wire_tension"):
        vis.write_replay(run, tmp_path, rig)


# ---- live ----------------------------------------------------------------------------------

class CountingMeshcat(RecordingMeshcat):
    def __init__(self):
        super().__init__()
        self.body_updates, self.times = 0, []

    def SetTransform(self, path, X, time=None):
        super().SetTransform(path, X, time)
        self.body_updates += path == "/cdpr/aircraft"

    def SetSimulationTime(self, t):
        self.times.append(t)


def test_live_visualiser_publishes_every_period_and_leaves_the_run_unchanged():
    s = cd.load_scenario(overrides=["duration=0.1"])
    fake = CountingMeshcat()
    live = cd.simulate(s, callbacks=[vis.meshcat_callback(fake, s.wind, publish_period=0.02)])
    assert fake.body_updates >= 6 and fake.times[-1] == pytest.approx(0.1)
    assert np.diff(sorted(set(np.round(fake.times, 9)))).min() == pytest.approx(0.02)
    plain = cd.simulate(s)
    # Publish events end integrator steps (so the error-controlled steps differ a little),
    # nothing else: the trajectories agree to the integrator's tolerance.
    np.testing.assert_allclose(live.column("aircraft_rpy", "pitch"),
                               plain.column("aircraft_rpy", "pitch"), atol=2e-6)
    final = fake.transforms["/cdpr/aircraft"].translation()
    np.testing.assert_allclose(final, live["aircraft_state"][-1, :3], atol=1e-6)
