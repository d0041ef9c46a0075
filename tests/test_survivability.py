"""``cdpr-drake faults``: the survivability table, its files and its numbers recomputed from
the saved logs."""

import json
import os

import numpy as np
import pytest

from cdpr_drake.cli import main
from cdpr_drake.simulate import Results
from cdpr_drake.survivability import SURVIVABILITY_END, SURVIVABILITY_START

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("faults")
    readme = out / "README.md"
    readme.write_text(f"# x\n\n{SURVIVABILITY_START}\nold\n{SURVIVABILITY_END}\n\ntail\n")
    code = main(["faults", "--set", "tension.criterion=!MinTensionCriterion {}", "--wires",
                 "w4", "--break-time", "0.3", "--duration", "0.6", "--output", str(out),
                 "--update", str(readme)])
    assert code == 0
    return out, readme


def test_faults_writes_its_table_json_figure_and_logs(study):
    out, readme = study
    assert sorted(os.listdir(out / "logs")) == ["w4_aware", "w4_plain"]
    for mode in ("plain", "aware"):
        assert os.path.exists(out / "logs" / f"w4_{mode}" / "health.json")
    assert os.path.getsize(out / "survivability.png") > 10000
    table = (out / "survivability.md").read_text()
    assert "| w4 |" in table and "plain optimiser / fault-aware" in table
    text = readme.read_text()
    assert "old" not in text and "| w4 |" in text and text.endswith("tail\n")
    data = json.load(open(out / "survivability.json"))
    assert [r["wire"] for r in data["rows"]] == ["w4"]
    assert data["rows"][0]["best_static_min_tension"] == pytest.approx(0.0, abs=0.05)


def test_the_table_numbers_are_those_of_the_logs(study):
    out, _ = study
    row = json.load(open(out / "survivability.json"))["rows"][0]
    for mode in ("plain", "aware"):
        r = Results.load(out / "logs" / f"w4_{mode}")
        after = r.time >= 0.3
        dev = np.linalg.norm(r["aircraft_state"][:, :3] - r["desired_motion"][:, :3], axis=1)
        assert row[mode]["max_position_deviation"] == pytest.approx(dev[after].max(), rel=1e-12)
        assert row[mode]["final_position_deviation"] == pytest.approx(dev[-1], rel=1e-12)
        slack = np.delete(r["wire_slack"] > 0.5, 3, axis=1).any(axis=1) & after
        first = r.time[np.flatnonzero(slack)[0]] - 0.3 if slack.any() else None
        assert row[mode]["first_slack_after"] == pytest.approx(first)
        verdict = json.load(open(out / "logs" / f"w4_{mode}" / "health.json"))["verdict"]
        assert row[mode]["verdict"] == verdict
        assert row[mode]["broken_wire_max_tension_after"] == 0.0
    assert row["aware"]["distribution_always_existed"] is True  # w4: best minimum 0 N
    # Seen by the tension sample at 0.31 s (the one at 0.30 s reads the state before the
    # break's update), known 0.02 s later, logged from the next log sample: 0.332 s.
    assert row["aware"]["detected_after"] == pytest.approx(0.032, abs=1e-9)
    assert row["aware"]["relaxed_min_tension"] == pytest.approx(0.0, abs=0.5)


def test_unknown_wires_are_refused(tmp_path, capsys):
    assert main(["faults", "--wires", "w9", "--output", str(tmp_path)]) == 2
    assert "w9" in capsys.readouterr().err


def test_the_readme_and_model_show_the_survivability_table():
    for name in ("README.md", os.path.join("docs", "model.md")):
        with open(os.path.join(REPO, name), encoding="utf-8") as f:
            text = f.read()
        start, end = text.index(SURVIVABILITY_START), text.index(SURVIVABILITY_END)
        block = text[start:end]
        assert all(f"| w{i} |" in block for i in range(1, 9)), name


def test_static_minimum_tensions_are_the_max_min_lp_at_home():
    """One value per wire; the facts themselves are checked in tests/test_fault_tolerant.py."""
    from cdpr_drake.rig import load_rig
    from cdpr_drake.survivability import static_min_tensions

    values = static_min_tensions(load_rig())
    assert list(values) == [f"w{i}" for i in range(1, 9)]
    assert values["w1"] == pytest.approx(1.14, abs=0.05)
    assert values["w5"] == pytest.approx(values["w6"], abs=1e-9)  # mirror-image wires
    assert values["w3"] == pytest.approx(values["w7"], abs=1e-9)
