"""An unstable scenario (``kp`` 1e4 with a 1-ms sampled servo) through ``cdpr-drake run``'s
code path: a report whose verdict is fail, not a crash of the post-processing (the balance's
forward kinematics does not converge on the logs of a run gone unstable)."""

import json
import os

from cdpr_drake.scenario.scenario import load_scenario
from cdpr_drake.studies.experiment import run_paper_experiment
from cdpr_drake.studies.metrics import failed_runs

UNSTABLE = ["controller.kp=[1e4, 1e4, 1e4, 1e4, 1e4, 1e4, 1e4, 1e4]",
            "controller.servo_period=0.001"]


def test_an_unstable_run_gives_a_fail_report_not_a_crash(tmp_path):
    out = tmp_path / "results"
    summary = run_paper_experiment(str(out), quick=True, duration=0.6, echo=None,
                                   scenario=load_scenario(overrides=UNSTABLE))
    assert set(failed_runs(summary)) == {"stiffness", "min_tension", "paper"}
    reasons = [summary["balance"][k].get("not_measured", "") for k in ("stiffness",
                                                                        "min_tension")]
    assert any("did not converge" in r for r in reasons), reasons
    assert "balance_lift_moment" not in summary["figures"]
    text = (out / "summary.md").read_text()
    assert "failed their health checks" in text and "is withheld" in text
    assert json.loads((out / "summary.json").read_text())["health"]["stiffness"]["verdict"] \
        == "fail"
    assert "COMPLETE" in os.listdir(out) and "INCOMPLETE" not in os.listdir(out)
