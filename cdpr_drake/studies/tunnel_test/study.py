"""The error budget under each tension criterion: forced pitch at several k and airspeeds.

:func:`criterion_study` flies a forced-oscillation test (default the shipped ``forced_pitch``)
at each reduced frequency k (the frequency f = k V / (pi c)), airspeed and tension criterion,
and splits each derivative's balance error (FK + accelerometer, tared, per sensor set) into the
body not following the command (truth_actual - truth_commanded) and the balance itself
(balance - truth_actual). Does the stiffness-maximising distribution measure better than
minimum tension, and where?
"""

import copy
import csv
import math
import os

from cdpr_drake.studies.tunnel_test.config import load_tunnel_test, test_scenario
from cdpr_drake.studies.tunnel_test.run import tunnel_test

__all__ = ["STUDY_KS", "STUDY_AIRSPEEDS", "STUDY_CRITERIA", "criterion_study",
           "study_table", "study_text", "write_study"]

STUDY_KS = (0.01, 0.025, 0.05, 0.1)
STUDY_AIRSPEEDS = (20.0, 30.0, 40.0)
#: criterion key -> the --set override that selects it
STUDY_CRITERIA = {"stiffness": "tension.criterion=!StiffnessCriterion {weights: [0.3, 0.3, 0.4], "
                               "normalization: elastic}",
                  "min_tension": "tension.criterion=!MinTensionCriterion {}"}
_SOURCE = "balance_fk_accelerometer_tared_{}"


def criterion_study(test="forced_pitch", ks=STUDY_KS, airspeeds=STUDY_AIRSPEEDS,
                    criteria=tuple(STUDY_CRITERIA), sensor_sets=("ideal", "realistic"),
                    cycles=None) -> list:
    """Rows ``{criterion, airspeed, k, frequency_hz, derivative, truth_commanded, tracking,
    balance_<set>, ci95_<set>}`` (module doc); ``cycles`` overrides the motion's."""
    base = load_tunnel_test(test) if isinstance(test, str) else copy.deepcopy(test)
    chord = test_scenario(base).wind.chord
    rows = []
    for criterion in criteria:
        for airspeed in airspeeds:
            for k in ks:
                t = copy.deepcopy(base)
                t.name = f"{base.name}_{criterion}_{airspeed:g}_{k:g}"
                t.overrides = list(base.overrides) + [STUDY_CRITERIA[criterion],
                                                      f"wind.airspeed={airspeed}"]
                t.sensor_sets, t.estimators = list(sensor_sets), ["fk_accelerometer"]
                t.motion.frequency_hz = k * airspeed / (math.pi * chord)
                if cycles is not None:
                    t.motion.cycles = int(cycles)
                result = tunnel_test(t)
                for name, d in result.derivatives.items():
                    truth = d["truth_commanded"]["value"]
                    row = {"criterion": criterion, "airspeed": airspeed, "k": k,
                           "frequency_hz": t.motion.frequency_hz, "derivative": name,
                           "truth_commanded": truth,
                           "tracking": d["truth_actual"]["value"] - truth}
                    for s in sensor_sets:
                        v = d[_SOURCE.format(s)]
                        row[f"balance_{s}"] = v["value"] - d["truth_actual"]["value"]
                        row[f"total_{s}"] = v["value"] - truth
                        row[f"ci95_{s}"] = v["ci95"]
                    rows.append(row)
    return rows


def study_table(rows, derivative="Cm_q_plus_alphadot") -> str:
    """Markdown: per criterion, airspeed and k, the error of ``derivative`` [% of
    truth_commanded]: tracking, and the total with each sensor set (± its 95 %)."""
    sets = sorted({key[len("total_"):] for r in rows for key in r if key.startswith("total_")})
    head = ["criterion", "V [m/s]", "k", "tracking [%]"] + [f"total, {s} [%]" for s in sets]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if r["derivative"] != derivative:
            continue
        scale = 100.0 / abs(r["truth_commanded"])
        cells = [r["criterion"], f"{r['airspeed']:g}", f"{r['k']:g}",
                 f"{scale * r['tracking']:+.2f}"]
        cells += [f"{scale * r[f'total_{s}']:+.2f} ± {scale * r[f'ci95_{s}']:.2g}" for s in sets]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def study_text(rows) -> str:
    """The study's tables, one per derivative (what ``cdpr-drake tunnel-test --study``
    prints and pastes into the README)."""
    names = list(dict.fromkeys(r["derivative"] for r in rows))
    criteria = list(dict.fromkeys(r["criterion"] for r in rows))

    def mean_tracking(name, criterion):
        errors = [abs(r["tracking"] / r["truth_commanded"]) for r in rows
                  if r["derivative"] == name and r["criterion"] == criterion]
        return 100.0 * sum(errors) / len(errors)

    verdict = "Mean |tracking error| over the grid: " + "; ".join(
        f"{name} " + ", ".join(f"{c} {mean_tracking(name, c):.2f} %" for c in criteria)
        for name in names) + "."
    return "\n\n".join([verdict] + [f"{name}, error against truth_commanded [%]:\n\n"
                                     f"{study_table(rows, name)}" for name in names])


def write_study(rows, folder) -> dict:
    """``study.csv`` and ``figures/derivatives_vs_k.png`` in ``folder``."""
    from cdpr_drake.studies.tunnel_test.output import _figure

    os.makedirs(os.path.join(folder, "figures"), exist_ok=True)
    paths = {"study": os.path.join(folder, "study.csv"),
             "figure": os.path.join(folder, "figures", "derivatives_vs_k.png")}
    keys = list(rows[0])
    with open(paths["study"], "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(rows)
    names = list(dict.fromkeys(r["derivative"] for r in rows))
    fig = _figure((11.0, 7.0))
    axes = fig.subplots(2, 2).ravel()
    for ax, name in zip(axes, names):
        for criterion in dict.fromkeys(r["criterion"] for r in rows):
            for airspeed in dict.fromkeys(r["airspeed"] for r in rows):
                sel = [r for r in rows if r["derivative"] == name and r["criterion"] == criterion
                       and r["airspeed"] == airspeed]
                k = [r["k"] for r in sel]
                ax.plot(k, [r["truth_commanded"] for r in sel], "k:", lw=0.8)
                for s in [key[6:] for key in sel[0] if key.startswith("total_")]:
                    ax.errorbar(k, [r["truth_commanded"] + r[f"total_{s}"] for r in sel],
                                yerr=[r[f"ci95_{s}"] for r in sel], marker="o", ms=3,
                                capsize=2, label=f"{criterion}, {airspeed:g} m/s, {s}")
        ax.set_title(name)
        ax.set_xlabel("k")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=6)
    fig.suptitle("Identified derivatives against k (dotted: truth_commanded)")
    fig.tight_layout()
    fig.savefig(paths["figure"])
    return paths
