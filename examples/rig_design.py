"""Where the pulleys must go for internal tension to raise the pitch stiffness K_bb.

On the seed rig every pulley and O' lie in the plane x = 0, the attachments in the body x-y
plane, and the manoeuvre is a pure pitch: then a null-space tension changes K_bb by exactly zero
(docs/model.md §7.4), so the stiffness criterion cannot raise it. This study moves pulleys out of
that plane, along the tunnel axis x, by an offset d, and measures how much K_bb the stiffness LP
gains over minimum tension along the paper's manoeuvre (beta from +6 to -10 deg at the home
position), with the tension block exactly as the paper scenario runs it: the Eq. 19
feed-forward of the ramp, the Eq. 20 bounds shrunk by the 15 N margin, so every tension is
inside [t_min, t_max] and every sample is inside the wrench-feasible workspace (an offset where a
sample has no feasible tensions is reported infeasible, and no gain is given for it).

Three moves: the side pulleys B3/B4 and B7/B8 together; the floor and ceiling pulleys B1/B2 and
B5/B6 together; all pulleys (the same as moving O' off the plane by -d). Two LPs: the paper's
weights (0.3, 0.3, 0.4) and pitch only (0, 0, 1), the most K_bb internal tension can give.

    python examples/rig_design.py [--output docs/figures] [--update-readme README.md]

prints the table, writes ``rig_design.png`` and, with ``--update-readme``, replaces the table
between the rig-design markers of the README.
"""

import argparse
import os
import sys
from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RotationMatrix

import cdpr_drake as cd
from cdpr_drake.studies.analysis.figures import new_figure, save_figure
from cdpr_drake.scenario.scenario import MinTensionCriterion, StiffnessCriterion, TensionOptimizerConfig
from cdpr_drake.model.stiffness import stiffness_matrix
from cdpr_drake.systems.tension_optimizer import TensionOptimizer
from cdpr_drake.model.trajectory import PitchRamp

COMMAND = "python examples/rig_design.py"
README_START = "<!-- rig-design:start -->"
README_END = "<!-- rig-design:end -->"

#: Pulley moves: label -> (wire indices whose pulley moves by +d along x).
MOVES = {
    "side pulleys B3/B4, B7/B8": (2, 3, 6, 7),
    "floor and ceiling pulleys B1/B2, B5/B6": (0, 1, 4, 5),
    "all pulleys (O' off the plane by -d)": tuple(range(8)),
}
OFFSETS = np.round(np.arange(0.0, 0.30001, 0.025), 3)     # m
TABLE_OFFSETS = (0.05, 0.1, 0.2)                          # m
SAMPLE_TIMES = np.linspace(0.0, 4.0, 9)                   # s, the manoeuvre beta: +6 .. -10 deg
CRITERIA = {
    "min_tension": MinTensionCriterion(),
    "paper_weights": StiffnessCriterion(weights=[0.3, 0.3, 0.4]),
    "pitch_only": StiffnessCriterion(weights=[0.0, 0.0, 1.0]),
}


@dataclass(frozen=True)
class Row:
    """One rig: K_bb [N m/rad] per criterion per sample, and whether every sample is feasible."""

    move: str
    offset: float
    feasible: bool
    k_beta_beta: dict        # criterion -> (samples,)
    max_tension: float       # N, over the criteria and samples

    def gain(self, criterion) -> np.ndarray:
        """K_bb(criterion) - K_bb(min tension) per sample [N m/rad]."""
        return self.k_beta_beta[criterion] - self.k_beta_beta["min_tension"]

    def mean_gain_percent(self, criterion) -> float:
        return float(np.mean(100.0 * self.gain(criterion) / self.k_beta_beta["min_tension"]))


def moved_rig(rig, wires, offset):
    """The rig with the pulleys of ``wires`` moved by ``offset`` [m] along world x."""
    pulleys = np.array(rig.pulleys, float)
    pulleys[list(wires), 0] += offset
    return rig.replace(pulleys=pulleys)


def manoeuvre_stiffness(rig, criterion, times=SAMPLE_TIMES):
    """(K_bb (samples,), all feasible, max tension): the paper scenario's tension block with
    ``criterion`` along the pitch ramp, and K = K_e + K_g at the desired pose."""
    optimizer = TensionOptimizer(rig, TensionOptimizerConfig(criterion=criterion))
    ctx = optimizer.CreateDefaultContext()
    ramp = PitchRamp(rig.home_position)
    k_bb, feasible, t_max = [], True, 0.0
    for t in times:
        motion = ramp.motion_vector(t)
        ctx.SetTime(t)
        optimizer.GetInputPort("desired_motion").FixValue(ctx, motion)
        optimizer.initialize_state(ctx)
        feasible &= bool(optimizer.GetOutputPort("tension_status").Eval(ctx)[0] == 1.0)
        tensions = np.array(optimizer.GetOutputPort("desired_tension").Eval(ctx))
        R = RotationMatrix(Quaternion(motion[3:7] / np.linalg.norm(motion[3:7]))).matrix()
        k_bb.append(stiffness_matrix(rig, motion[:3], R, tensions)[4, 4])
        t_max = max(t_max, float(tensions.max()))
    return np.array(k_bb), feasible, t_max


def study(rig=None, moves=MOVES, offsets=OFFSETS):
    """One :class:`Row` per move and offset."""
    rig = cd.load_rig() if rig is None else rig
    rows = []
    for move, wires in moves.items():
        for d in offsets:
            moved = moved_rig(rig, wires, float(d))
            k, feasible, t_max = {}, True, 0.0
            for name, criterion in CRITERIA.items():
                k[name], ok, top = manoeuvre_stiffness(moved, criterion)
                feasible &= ok
                t_max = max(t_max, top)
            rows.append(Row(move, float(d), feasible, k, t_max))
    return rows


def format_table(rows) -> str:
    """The README's Markdown table: the table offsets, and the largest feasible offset."""
    lines = ["| pulleys moved along x | offset [m] | manoeuvre feasible | K_ββ, min tension "
             "[N m/rad] | gain, paper weights [N m/rad] | gain, pitch only [N m/rad] | "
             "gain, pitch only [%] |",
             "|---|---:|:---:|---:|---:|---:|---:|"]
    for move in dict.fromkeys(r.move for r in rows):
        mine = [r for r in rows if r.move == move]
        feasible = [r for r in mine if r.feasible]
        chosen = [r for r in mine if r.offset in TABLE_OFFSETS]
        if feasible and feasible[-1] not in chosen:
            chosen.append(feasible[-1])
        for r in sorted(chosen, key=lambda r: r.offset):
            if not r.feasible:
                lines.append(f"| {move} | {r.offset:.3f} | no | — | — | — | — |")
                continue
            k0 = r.k_beta_beta["min_tension"]
            paper, pitch = r.gain("paper_weights"), r.gain("pitch_only")
            lines.append(
                f"| {move} | {r.offset:.3f} | yes | {k0.min():.0f} – {k0.max():.0f} | "
                f"{_number(paper.min(), 1)} – {_number(paper.max(), 1)} | "
                f"{_number(pitch.min(), 1)} – {_number(pitch.max(), 1)} | "
                f"{_number(r.mean_gain_percent('pitch_only'), 2)} |")
    return "\n".join(lines)


def _number(value, digits) -> str:
    """``value`` with ``digits`` decimals, and no "-0.0" for a rounding-level negative."""
    text = f"{value:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text


def render_readme_section(rows) -> str:
    return (f"Regenerated by `{COMMAND} --output docs/figures --update-readme README.md`. "
            f"Ranges over the {len(SAMPLE_TIMES)} samples of the manoeuvre; the gain is "
            f"K_ββ(LP) − K_ββ(min tension) at the desired pose.\n\n" + format_table(rows))


def figure(rows, path) -> str:
    fig, axes = new_figure(1, 2, (12, 4.6))
    absolute, relative = axes[0]
    data = {}
    for k, move in enumerate(dict.fromkeys(r.move for r in rows)):
        mine = [r for r in rows if r.move == move]
        d = np.array([r.offset for r in mine])
        ok = np.array([r.feasible for r in mine])
        data[f"{move}: offset [m]"] = d
        for name, style in (("pitch_only", "-"), ("paper_weights", "--")):
            gain = np.array([np.mean(r.gain(name)) if r.feasible else np.nan for r in mine])
            pct = np.array([r.mean_gain_percent(name) if r.feasible else np.nan for r in mine])
            # Gains at rounding level (the plane's exact zeros, §7.4) are drawn as zeros.
            gain, pct = (np.where(np.abs(v) < 1e-6, 0.0, v) for v in (gain, pct))
            label = f"{move}, {name.replace('_', ' ')}" + (
                " (dashed, on the solid line)" if name == "paper_weights" else "")
            absolute.plot(d, gain, style, marker="o", ms=3, color=f"C{k}", label=label)
            relative.plot(d, pct, style, marker="o", ms=3, color=f"C{k}")
            data[f"{move}: {name} gain [N m/rad]"] = gain
            data[f"{move}: {name} gain [%]"] = pct
        if (~ok).any():
            absolute.plot(d[~ok], np.zeros((~ok).sum()), "x", color=f"C{k}", ms=9)
    absolute.set_xlabel("pulley offset d along x [m]")
    absolute.set_ylabel("mean K_ββ gain over min tension [N m/rad]")
    absolute.set_title("x: no feasible tensions along the manoeuvre", fontsize=9)
    absolute.legend(fontsize=7, loc="upper left")
    relative.set_xlabel("pulley offset d along x [m]")
    relative.set_ylabel("mean K_ββ gain [%]")
    relative.set_title("the paper reports +9 % (7600–8000 → 8300–8700 N m/rad)", fontsize=9)
    for ax in axes[0]:
        ax.grid(True, alpha=0.3)
    return save_figure(fig, path, COMMAND, data)


def update_readme(path, rows) -> None:
    with open(path) as f:
        text = f.read()
    if README_START not in text or README_END not in text:
        raise ValueError(f"{path} has no {README_START} ... {README_END} block to replace")
    start, end = text.index(README_START) + len(README_START), text.index(README_END)
    text = text[:start] + "\n" + render_readme_section(rows) + "\n" + text[end:]
    with open(path, "w") as f:
        f.write(text)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--output", default="results/rig_design")
    parser.add_argument("--update-readme", default=None, metavar="README.md")
    args = parser.parse_args(argv)
    rows = study()
    print(format_table(rows))
    os.makedirs(args.output, exist_ok=True)
    print(figure(rows, os.path.join(args.output, "rig_design.png")))
    if args.update_readme:
        update_readme(args.update_readme, rows)
        print(f"updated {args.update_readme}")
    return rows


if __name__ == "__main__":
    main(sys.argv[1:])
