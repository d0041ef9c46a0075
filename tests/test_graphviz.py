"""Block diagrams of scenarios: labels with each block's config, the committed diagrams/ fresh,
users' scenarios with plugins, a readable layout, and no Graphviz needed for the .dot."""

import html
import os
import re
import shutil
import subprocess
import textwrap
from dataclasses import dataclass, field
from typing import Optional

import pytest
from committed_numbers import REGENERATE, Tolerance, compare

from cdpr_drake.view import diagrams as graphviz
from cdpr_drake.cli import main
from cdpr_drake.view.diagrams import EXAMPLE_DIAGRAMS, describe_config, diagram_dot
from cdpr_drake.scenario.scenario import load_scenario

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _node_texts(dot):
    """The text lines of every node label of a .dot: (node id, [lines])."""
    out = {}
    for node, label in re.findall(r"^(\w+) \[label=<(.*)>\];$", dot, flags=re.M):
        cells = re.findall(r"<TD[^>]*>(.*?)</TD>", label)
        lines = []
        for cell in cells:
            for part in re.split(r"<BR[^>]*/>", cell):
                text = html.unescape(re.sub(r"<[^>]+>", "", part)).strip()
                if text:
                    lines.append(text)
        out[node] = lines
    return out


def _edges(dot):
    return set(re.findall(r'^(\w+) -> (\w+) \[label="([^"]*)"\];$', dot, flags=re.M))


@pytest.fixture(scope="module")
def paper_dot():
    return diagram_dot(load_scenario())


def test_blocks_are_labelled_with_their_short_name_and_config(paper_dot):
    nodes = _node_texts(paper_dot)
    assert set(nodes) == {"control__desired_trajectory", "control__tension_optimizer",
                          "control__joint_reference", "control__controller", "rig__drives",
                          "rig__wires", "rig__aircraft", "rig__wind",
                          "rig__drive_state_split", "rig__wire_forces_split", "rig__torque_split"}
    assert nodes["rig__wire_forces_split"] == ["wire_forces_split", "Demultiplexer"]
    joined = {k: " ".join(v) for k, v in nodes.items()}
    assert joined["control__tension_optimizer"].startswith("tension_optimizer TensionOptimizer")
    assert ("tension: StiffnessCriterion (weights=(0.3, 0.3, 0.4), normalization=elastic)"
            in joined["control__tension_optimizer"])
    assert "every 0.01 s, bound margin 15 N" in joined["control__tension_optimizer"]
    assert ("controller: PdFeedforwardConfig (kp=(10, 10, 5.5×6), kd=(0.25, 0.25, 0.15×6), "
            "servo_period=0)" in joined["control__controller"])
    assert "wind: QuasiSteadyWind (airspeed=30," in joined["rig__wind"]
    assert "8 drives, torque in [-15.8, 15.8] N m" in joined["rig__drives"]
    # No full class paths or template suffixes anywhere.
    assert "cdpr_drake." not in paper_dot and "_[float]" not in paper_dot
    assert "𝓣" not in paper_dot


def test_the_edges_are_the_connections_of_diagram_py(paper_dot):
    """The wiring of build_rig/build_control (diagram.py), written out by hand; an arrow is
    labelled with the input it feeds, or, into a Demultiplexer's numbered input, with the
    output that feeds it: the signal's name, never "u0"."""
    c, r = "control__", "rig__"
    expected = {
        (f"{c}desired_trajectory", f"{c}tension_optimizer", "desired_motion"),
        (f"{c}desired_trajectory", f"{c}joint_reference", "desired_motion"),
        (f"{c}tension_optimizer", f"{c}joint_reference", "desired_tension"),
        (f"{c}tension_optimizer", f"{c}controller", "desired_tension"),
        (f"{c}joint_reference", f"{c}controller", "joint_reference"),
        (f"{c}controller", f"{r}drives", "torque"),
        # The drives' continuous state and the wires' forces vector, each split by a
        # Demultiplexer (two Python callbacks fewer per derivative evaluation).
        (f"{r}drives", f"{r}drive_state_split", "continuous_state"),
        (f"{r}drive_state_split", f"{c}controller", "drive_state"),
        (f"{r}drive_state_split", f"{r}wires", "drive_state"),
        (f"{r}wires", f"{r}wire_forces_split", "wire_forces"),
        (f"{r}wire_forces_split", f"{r}drives", "wire_tension"),
        (f"{r}aircraft", f"{r}wires", "aircraft_state"),
        (f"{r}wire_forces_split", f"{r}aircraft", "wire_wrench"),
        (f"{r}wind", f"{r}aircraft", "aero_wrench"),
        (f"{r}aircraft", f"{r}wind", "aircraft_state"),
        # The drives' applied torque and saturation flags, split for the log (one Python
        # callback fewer per log sample).
        (f"{r}drives", f"{r}torque_split", "applied_and_saturated"),
    }
    assert _edges(paper_dot) == expected
    assert not any(re.fullmatch(r"[uy]\d+", label) for _, _, label in _edges(paper_dot))


def test_the_min_tension_scenario_names_its_criterion_and_draws_differently(paper_dot):
    min_tension = diagram_dot(EXAMPLE_DIAGRAMS["wind_tunnel_min_tension"]())
    assert "tension: MinTensionCriterion" in min_tension
    assert "StiffnessCriterion" not in min_tension
    pd_only = diagram_dot(EXAMPLE_DIAGRAMS["wind_tunnel_pd_only"]())
    assert "controller: PdConfig (kp=" in pd_only and "PdController" in pd_only
    assert len({paper_dot, min_tension, pd_only}) == 3


@pytest.mark.parametrize("name", sorted(EXAMPLE_DIAGRAMS))
def test_committed_diagrams_are_fresh(name):
    path = os.path.join(REPO, "diagrams", f"{name}.dot")
    with open(path) as f:
        committed = f.read()
    fresh = diagram_dot(EXAMPLE_DIAGRAMS[name]())
    # The labels echo configs and rig data (exact to print, a limit such as 15.8 N m derived
    # from the rig): 1e-9 relative.
    problems = compare(committed, fresh, default=Tolerance(rel=1e-9), what=f"diagrams/{name}.dot")
    assert not problems, "\n".join(problems)
    # The committed SVG is the drawing of the committed text: every line of every label is in it.
    with open(os.path.join(REPO, "diagrams", f"{name}.svg")) as f:
        svg_texts = {html.unescape(t).strip() for t in re.findall(r"<text[^>]*>(.*?)</text>",
                                                                  f.read())}
    for node, lines in _node_texts(committed).items():
        for line in lines:
            assert line in svg_texts, (f"diagrams/{name}.svg lacks {line!r} of {node} in "
                                       f"diagrams/{name}.dot: {REGENERATE}")


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz's dot is not installed "
                    "(.ci/run installs it); the committed SVGs are checked above")
def test_layout_is_about_as_wide_as_tall(tmp_path, paper_dot):
    dot_path = tmp_path / "d.dot"
    dot_path.write_text(paper_dot)
    svg = subprocess.run(["dot", "-Tsvg", str(dot_path)], check=True, capture_output=True,
                         text=True).stdout
    width, height = (float(v) for v in re.search(r'<svg width="([\d.]+)pt" height="([\d.]+)pt"',
                                                 svg).groups())
    assert 0.5 < width / height < 2.0, (width, height)
    assert width < 1200  # pt; Drake's own drawing of this diagram is 4 600 pt wide


def test_describe_config_shows_changed_fields_and_compresses_runs():
    @dataclass
    class Inner:
        std: list = field(default_factory=lambda: [0.0, 0.0, 0.0])

    @dataclass
    class Demo:
        a: float = 1.0
        b: Optional[float] = None
        gains: list = field(default_factory=lambda: [10.0, 10.0, 5.5, 5.5, 5.5])
        name: str = "x"
        flag: bool = False
        inner: Inner = field(default_factory=Inner)
        empty: list = field(default_factory=list)

    assert describe_config(Demo()) == ("Demo (a=1, gains=(10, 10, 5.5×3), name=x, +2 more at "
                                       "their defaults)")
    changed = Demo(flag=True, inner=Inner([1.5, 0.0, 1.5]), b=2.0)
    assert describe_config(changed) == ("Demo (a=1, b=2, gains=(10, 10, 5.5×3), flag=true, "
                                        "inner.std=(1.5, 0, 1.5), +1 more at their defaults)")
    assert describe_config(Demo(), always=0) == "Demo (+5 more at their defaults)"


PLUGIN = '''
from dataclasses import dataclass

import cdpr_drake as cd
from cdpr_drake.systems.controller import PAPER_KD, PAPER_KP, PdController


@dataclass
class DrawnPdConfig:
    scale: float = 1.0


@cd.register_block("controller", DrawnPdConfig)
def build(config, rig):
    return PdController(rig, kp=[config.scale * k for k in PAPER_KP], kd=PAPER_KD)
'''


def test_diagrams_of_a_users_scenario_with_plugins(tmp_path, capsys, clean_registry):
    (tmp_path / "drawn_pd.py").write_text(textwrap.dedent(PLUGIN))
    scenario = tmp_path / "my_rig_test.yaml"
    scenario.write_text("plugins: [drawn_pd.py]\nname: mine\n"
                        "controller: !DrawnPdConfig {scale: 3}\n"
                        "tension:\n  criterion: !MinTensionCriterion {}\n")
    out = tmp_path / "out"
    assert main(["diagrams", str(scenario), "paper_section6", "--output", str(out),
                 "--no-svg"]) == 0
    assert sorted(os.listdir(out)) == ["my_rig_test.dot", "paper_section6.dot"]
    text = (out / "my_rig_test.dot").read_text()
    assert "controller: DrawnPdConfig (scale=3)" in " ".join(
        " ".join(v) for v in _node_texts(text).values())
    assert "tension: MinTensionCriterion" in text and "mine: the closed loop" in text
    printed = capsys.readouterr().out.split()
    assert str(out / "my_rig_test.dot") in printed


def test_without_graphviz_the_dot_is_written_and_one_line_says_so(tmp_path, capsys,
                                                                   monkeypatch):
    monkeypatch.setattr(graphviz.shutil, "which", lambda name: None)
    assert main(["diagrams", "paper_section6", "--output", str(tmp_path)]) == 0
    assert os.listdir(tmp_path) == ["paper_section6.dot"]
    out = capsys.readouterr().out
    assert out.count(graphviz.SVG_NEEDS_GRAPHVIZ) == 1 and "Traceback" not in out


def test_two_scenarios_with_one_file_name_are_refused(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    for folder in (a, b):
        (folder / "same.yaml").write_text("duration: 1\n")
    with pytest.raises(ValueError, match="same file"):
        graphviz.write_diagrams(tmp_path / "out", [a / "same.yaml", b / "same.yaml"], svg=False)


def test_make_run_says_in_one_line_when_it_writes_no_svg(tmp_path, monkeypatch):
    from cdpr_drake.studies.experiment import write_block_diagrams

    monkeypatch.setattr(graphviz.shutil, "which", lambda name: None)
    lines = []
    written = write_block_diagrams(str(tmp_path), [load_scenario()], echo=lines.append)
    assert [os.path.splitext(p) for p in written] == [
        (os.path.join("diagrams", "paper_section6_stiffness"), ".dot")]
    assert lines == [graphviz.SVG_NEEDS_GRAPHVIZ]
