"""Block diagrams as Graphviz files: ``cdpr-drake diagrams`` (or ``make diagrams``).

Drake names Graphviz nodes after process-wide system ids, which change with the
order systems were created; :func:`stable_dot` renumbers them by first
appearance so the same diagram always gives the same text, and the committed
files in ``diagrams/`` can be compared with what the code builds today
(tests/test_diagrams.py). The example diagrams are built without loggers, so
they show the control structure only.
"""

import os
import re
import shutil
import subprocess

from cdpr_drake.diagram import build_diagram
from cdpr_drake.scenario import MinTensionCriterion, PdConfig, load_scenario

__all__ = ["EXAMPLE_DIAGRAMS", "stable_dot", "diagram_dot", "write_diagrams"]

_ID = re.compile(r"(digraph _|clusters|cluster|(?<![A-Za-z0-9_])s)(\d+)")


def stable_dot(text: str) -> str:
    """Renumber Drake's system ids in order of first appearance and sort the edges."""
    mapping = {}

    def renumber(match):
        old = match.group(2)
        new = mapping.setdefault(old, str(len(mapping)))
        return match.group(1) + new

    lines = _ID.sub(renumber, text).split("\n")
    # Drake emits the edges in hash-map order: sort each run of edge lines.
    out, run = [], []
    for line in lines + [""]:
        if " -> " in line:
            run.append(line)
            continue
        out.extend(sorted(run))
        run = []
        out.append(line)
    return "\n".join(out[:-1])


def _paper():
    return load_scenario()


def _min_tension():
    s = load_scenario()
    s.tension.criterion = MinTensionCriterion()
    return s


def _pd_only():
    s = load_scenario()
    s.controller = PdConfig()
    return s


#: file stem -> scenario factory
EXAMPLE_DIAGRAMS = {
    "wind_tunnel_stiffness": _paper,
    "wind_tunnel_min_tension": _min_tension,
    "wind_tunnel_pd_only": _pd_only,
}


def diagram_dot(scenario, max_depth: int = 2) -> str:
    """The stable Graphviz text of the diagram ``build_diagram(scenario)`` makes (no loggers);
    depth 2 shows the blocks inside the rig and control parts."""
    built = build_diagram(scenario, log=False)
    return stable_dot(built.diagram.GetGraphvizString(max_depth=max_depth))


def write_diagrams(folder="diagrams", svg=True) -> list:
    """Write ``<name>.dot`` (and ``<name>.svg`` with Graphviz's ``dot``) for each example."""
    os.makedirs(folder, exist_ok=True)
    dot_exe = shutil.which("dot") if svg else None
    if svg and dot_exe is None:
        raise FileNotFoundError("Graphviz's `dot` is not on PATH; install graphviz "
                                "(apt-get install graphviz) or pass --no-svg")
    written = []
    for name, make in EXAMPLE_DIAGRAMS.items():
        text = diagram_dot(make())
        path = os.path.join(folder, f"{name}.dot")
        with open(path, "w") as f:
            f.write(text)
        written.append(path)
        if dot_exe:
            svg_path = os.path.join(folder, f"{name}.svg")
            subprocess.run([dot_exe, "-Tsvg", path, "-o", svg_path], check=True)
            written.append(svg_path)
    return written
