"""replay.html in a real browser: headless Chromium opens it from disk (no server), the WebGL
canvas draws the scene with the wires in their tension colours where the logs put them, and
the animation plays. Also: the README's screenshot is what the code draws today.

Skipped only where no Chromium or ChromeDriver is installed (.ci/run installs Debian's
chromium and chromium-driver)."""

import colorsys
import io
import os

import numpy as np
import pytest
from matplotlib.image import imread
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RotationMatrix

from cdpr_drake.view import browser, replay as vis
from cdpr_drake.model.rig import load_rig
from replay_runs import moving_run

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

pytestmark = pytest.mark.skipif(
    browser.find_chromium() is None or browser.find_chromedriver() is None,
    reason="no Chromium or ChromeDriver on this machine: apt-get install chromium "
           "chromium-driver (.ci/run installs them)")

SIZE = (960, 720)


@pytest.fixture(scope="module")
def rig():
    return load_rig()


@pytest.fixture(scope="module")
def replay(tmp_path_factory, rig):
    run = moving_run(rig, duration=4.0)
    return run, vis.write_replay(run, str(tmp_path_factory.mktemp("replay")), rig)


# The animation's own clock: its actions' time ("viewer.animator.time" is only the display's,
# and a seek does not update it).
_TIME = "Math.max(...viewer.animator.actions.map(a => a.time))"


def _png(data):
    return imread(io.BytesIO(data), format="png")[..., :3]


def _hue(rgb):
    return colorsys.rgb_to_hsv(*rgb)[0]


def _hue_distance(a, b):
    d = abs(a - b) % 1.0
    return min(d, 1.0 - d)


# The scene as the page holds it: each wire's two ends in world coordinates (Drake's z-up
# frame: the page's three.js scene turns it y-up under one root rotation, undone here by
# taking positions relative to that root), its material colour, and five points along its
# middle on the screen.
_SCENE = """(() => {
  const THREE = MeshCat.THREE;
  const root = viewer.scene_tree.find(["cdpr"]).object;
  const toWorld = new THREE.Matrix4().copy(root.parent.matrixWorld).invert();
  const out = {};
  for (const name of NAMES) {
    const group = viewer.scene_tree.find(["cdpr", "wires", name]).object;
    const mesh = viewer.scene_tree.find(["cdpr", "wires", name, "wire", "<object>"]).object;
    group.updateWorldMatrix(true, true);
    const a = new THREE.Vector3(0, 0, 0).applyMatrix4(group.matrixWorld);
    const b = new THREE.Vector3(0, 0, 1).applyMatrix4(group.matrixWorld);
    const pixels = [0.3, 0.4, 0.5, 0.6, 0.7].map(f => {
      const p = a.clone().lerp(b, f).project(viewer.camera);
      return [(p.x + 1) / 2 * innerWidth, (1 - p.y) / 2 * innerHeight];
    });
    out[name] = {near: a.applyMatrix4(toWorld).toArray(), far: b.applyMatrix4(toWorld).toArray(),
                 color: mesh.material.color.toArray(), pixels: pixels};
  }
  return out;
})()"""


def test_replay_plays_from_disk_and_shows_the_wires_in_their_colours(replay, rig):
    run, path = replay
    idx, fps = vis.frame_samples(run.time)
    k = 45  # frame 45 = 1.5 s: w4 above t_max, w5 taut again
    i = idx[k]
    with browser.HeadlessChromium(size=SIZE) as page:
        browser.open_replay(page, path)
        # Plays on load, with no server behind it (the time moves; it may wrap past 4 s).
        start = page.evaluate(_TIME)
        page.wait_for(f"viewer.animator.playing && Math.abs({_TIME} - {start}) > 0.1",
                      timeout=20)
        page.evaluate(browser.seek_expression(k / fps))
        page.next_frame()
        scene = page.evaluate(_SCENE.replace("NAMES", repr(list(rig.wire_names))))
        first = _png(page.screenshot())
        page.evaluate("(viewer.animator.play(), true)")
        page.wait_for(f"{_TIME} > {k / fps} + 0.5", timeout=20)
        page.evaluate("(viewer.animator.pause(), true)")
        page.next_frame()
        second = _png(page.screenshot())
    assert first.shape[:2] == (SIZE[1], SIZE[0])

    # The page's scene is the logged sample: wire ends at B_i and A_i = p + R P_i.
    state = run["aircraft_state"][i]
    R = RotationMatrix(Quaternion(state[3:7] / np.linalg.norm(state[3:7]))).matrix()
    expected_rgb = vis.wire_colors(run["wire_tension"][i], run["wire_slack"][i], rig.t_min,
                                   rig.t_max)
    for w, name in enumerate(rig.wire_names):
        np.testing.assert_allclose(scene[name]["near"], rig.pulleys[w], atol=1e-5)
        np.testing.assert_allclose(scene[name]["far"], state[:3] + R @ rig.attachments[w],
                                   atol=1e-5)
        np.testing.assert_allclose(scene[name]["color"], expected_rgb[w], atol=1e-5)

    # Not blank: a lit scene of many colours, not one background.
    pixels = first.reshape(-1, 3)
    assert pixels.std() > 0.03 and len(np.unique((pixels * 255).astype(np.uint8), axis=0)) > 500

    # Each wire shows its colour along its middle (the hue survives the shading, the
    # saturation less so); where another wire or the model crosses it in front, a point
    # misses, so a wire counts as shown when one of its five points has its hue.
    shown = {}
    for w, name in enumerate(rig.wire_names):
        want = _hue(expected_rgb[w])
        hits = 0
        for x, y in (tuple(int(round(v)) for v in p) for p in scene[name]["pixels"]):
            patch = first[max(y - 2, 0):y + 3, max(x - 2, 0):x + 3].reshape(-1, 3)
            hits += any(_hue_distance(_hue(p), want) < 0.05 for p in patch
                        if colorsys.rgb_to_hsv(*p)[1] > 0.15 and max(p) > 0.15)
        shown[name] = hits
    assert all(hits >= 1 for hits in shown.values()), shown
    assert sum(shown.values()) >= 0.7 * 5 * len(shown), shown
    magenta = np.all(np.abs(first - np.array([1.0, 0.0, 1.0])) < 0.35, axis=-1)
    assert np.count_nonzero(magenta) > 20  # w4, above t_max (and the legend's swatch)

    # The animation advanced: the picture changed.
    changed = np.any(np.abs(second - first) > 8 / 255, axis=-1)
    assert changed.mean() > 0.002, changed.mean()


def test_the_readme_screenshot_is_what_the_replay_draws_today(tmp_path):
    """diagrams/replay.png is `make diagrams`' screenshot of the paper scenario's replay at
    t = 2 s (README); drawn again here, it may differ by rendering noise only."""
    from cdpr_drake.cli import main

    committed = os.path.join(REPO, "diagrams", "replay.png")
    assert main(["simulate", "paper_section6", "--quiet", "--output", str(tmp_path)]) == 0
    assert main(["replay", str(tmp_path), "--screenshot", str(tmp_path / "replay.png"),
                 "--at", "2"]) == 0
    fresh, old = imread(tmp_path / "replay.png")[..., :3], imread(committed)[..., :3]
    assert fresh.shape == old.shape, "diagrams/replay.png is stale: run `make diagrams`"
    differs = np.any(np.abs(fresh - old) > 24 / 255, axis=-1).mean()
    assert differs < 0.005, (f"diagrams/replay.png differs from today's replay in "
                             f"{100 * differs:.2f} % of its pixels: run `make diagrams`")


def test_a_missing_chromedriver_says_what_to_install(monkeypatch):
    monkeypatch.setenv("CDPR_CHROMEDRIVER", "no-such-chromedriver")
    assert browser.find_chromedriver() is None
    with pytest.raises(browser.BrowserError, match="apt-get install chromium-driver"):
        browser.HeadlessChromium()
