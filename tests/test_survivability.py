"""``cdpr-drake faults``: the survivability table, its files and its numbers recomputed from
the saved logs."""

import json
import os
import re

import numpy as np
import pytest
from committed_numbers import LEFT_OUT, REGENERATE, Tolerance, compare, exact

from cdpr_drake.cli import main
from cdpr_drake.sim.results import Results
from cdpr_drake.studies.survivability import SURVIVABILITY_END, SURVIVABILITY_START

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


def _committed_section(name) -> str:
    with open(os.path.join(REPO, name), encoding="utf-8") as f:
        text = f.read()
    start, end = text.index(SURVIVABILITY_START), text.index(SURVIVABILITY_END)
    return text[start + len(SURVIVABILITY_START):end].strip("\n")


#: Recomputed by the test (2 runs of 1.5 s each): a corner wire and a wingtip wire.
CHECKED_WIRES = ("w1", "w5")

#: Tolerances by column. Before the break and in its first milliseconds the run is as
#: deterministic as any (PHYSICS, 1e-6 relative): the static LP and the first slack. After it
#: the body tumbles and the motion is chaotic: another machine's rounding moves the maxima by
#: a few percent and the slack time by a few samples, and the final deviations (0.1 against
#: 0.5 mm, 14 against 15 degrees) anywhere: those are left out.
SURVIVABILITY_TOLERANCES = [
    (r"final ", LEFT_OUT),
    (r"/ max ", Tolerance(rel=0.05)),
    (r"slack for \[s\]", Tolerance(rel=0.0, abs=0.05)),
]


def _checked_rows_only(section) -> str:
    """The section without the table rows of the wires not in CHECKED_WIRES."""
    def kept(line):
        first = line.strip().strip("|").split("|")[0].strip()
        return not (re.fullmatch(r"w\d+", first) and first not in CHECKED_WIRES)
    return "\n".join(line for line in section.split("\n") if kept(line))


@pytest.fixture(scope="module")
def fresh_section():
    from cdpr_drake.studies.survivability import render_survivability_section, run_survivability

    return render_survivability_section(exact(run_survivability(wires=list(CHECKED_WIRES))))


@pytest.mark.parametrize("name", ["README.md", os.path.join("docs", "model.md")])
def test_the_survivability_tables_are_what_the_study_computes_today(name, fresh_section):
    """The committed tables are `cdpr-drake faults`' output: the same table in both files, a
    row per wire, and the rows of CHECKED_WIRES recomputed within SURVIVABILITY_TOLERANCES."""
    committed = _committed_section(name)
    assert committed == _committed_section("README.md"), (
        f"{name} and README.md hold different survivability tables: {REGENERATE}")
    wires = re.findall(r"^\| (w\d+) \|", committed, flags=re.M)
    assert wires == [f"w{i}" for i in range(1, 9)], (name, wires)
    problems = compare(_checked_rows_only(committed), fresh_section, SURVIVABILITY_TOLERANCES,
                       what=f"{name}, survivability table")
    assert not problems, "\n".join(problems)


def test_the_survivability_comparison_leaves_out_the_final_deviations(fresh_section):
    """A final deviation may differ at will; a max deviation 10 % off may not."""
    line = next(l for l in fresh_section.split("\n") if l.startswith("| w1 |"))
    cells = line.split("|")
    header = fresh_section.split("\n")[2]
    heads = [c.strip() for c in re.split(r"(?<!\\)\|", header)]
    final, peak = heads.index("final \\|p − p_d\\| [mm]"), heads.index("max \\|p − p_d\\| [mm]")
    table = "\n".join(fresh_section.split("\n")[2:4])

    def with_cell(col, text):
        return "\n".join([table, "|".join(cells[:col] + [text] + cells[col + 1:])])
    assert not compare(with_cell(final, " 999.0 / 999.0 "), "\n".join([table, line]),
                       SURVIVABILITY_TOLERANCES)
    plain = float(cells[peak].split("/")[0])
    wrong = compare(with_cell(peak, f" {1.1 * plain:.1f} / {cells[peak].split('/')[1]}"),
                    "\n".join([table, line]), SURVIVABILITY_TOLERANCES)
    assert len(wrong) == 1 and "max \\|p − p_d\\| [mm]" in wrong[0], wrong


def test_static_minimum_tensions_are_the_max_min_lp_at_home():
    """One value per wire; the facts themselves are checked in tests/test_fault_tolerant.py."""
    from cdpr_drake.model.rig import load_rig
    from cdpr_drake.studies.survivability import static_min_tensions

    values = static_min_tensions(load_rig())
    assert list(values) == [f"w{i}" for i in range(1, 9)]
    assert values["w1"] == pytest.approx(1.14, abs=0.05)
    assert values["w5"] == pytest.approx(values["w6"], abs=1e-9)  # mirror-image wires
    assert values["w3"] == pytest.approx(values["w7"], abs=1e-9)
